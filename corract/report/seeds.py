"""Success across training seeds: the seeds sweeps' manifests -> per-seed rates, C1's comparison.

A seeds sweep (`corract sweep seeds`, `seeds-standard`; pipeline/flows.py) writes
`results/sweeps/<sweep id>.json`: every point's overrides and the metrics files its stages wrote.
A manifest counts here when it sweeps a seed key (`train.seed` or `seed`) and nothing else but
`eval.policies` / `eval.scenarios` (which choose what runs, not how it trains: sweeps/seeds.yaml
splits its points by policy), at the report's profile, with no other fixed override: its points
then differ from the pipeline's training in the seed alone. Its points count once they ended
(ran, skipped or kept), so a sweep stopped midway gives the seeds it finished. Every other
manifest is left out with a note saying why. One (policy, scenario, seed) seen in several
manifests (the null point every seeds grid shares) is taken from the newest.

The spread across seeds is the uncertainty one training run cannot show: C1 compares two
policies by the Welch 95% interval of the difference of their mean per-seed strict success
(corract.report.claims.c1) wherever both have at least two seeds.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from corract.report.load import ReportInputError
from corract.report.stats import t95
from corract.sweep import CHOOSERS, SEED_KEYS


@dataclass(frozen=True)
class SeedRates:
    """One policy on one scenario: its strict success per training seed."""

    policy: str
    scenario: str
    seeds: tuple[str, ...]  # the seed values as the grid gives them (null: the profile's own)
    rates: tuple[float, ...]
    episodes: tuple[int, ...]
    sweeps: tuple[str, ...]

    @property
    def n(self) -> int:
        return len(self.rates)

    @property
    def mean(self) -> float:
        return float(np.mean(self.rates))

    @property
    def std(self) -> float:
        return float(np.std(self.rates, ddof=1)) if self.n > 1 else math.nan

    @property
    def ci(self) -> tuple[float, float]:
        """95% t interval of the mean across seeds (NaN for one seed)."""
        half = t95(self.n - 1) * self.std / math.sqrt(self.n) if self.n > 1 else math.nan
        return self.mean - half, self.mean + half

    def text(self) -> str:
        lo, hi = self.ci
        spread = f" [{100 * lo:.1f}, {100 * hi:.1f}]" if self.n > 1 else ""
        return f"{100 * self.mean:.1f}%{spread} over {self.n} seed(s)"


SeedRuns = dict[tuple[str, str], SeedRates]


def _manifest(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ReportInputError(f"{path}: not valid JSON: {err}") from err
    if not isinstance(data, dict) or not isinstance(data.get("points"), list):
        raise ReportInputError(f"{path}: points: expected a list (a sweep manifest)")
    return data


def load_seed_sweeps(sweeps_dir: str | Path | None, profile: str) -> tuple[SeedRuns, list[str]]:
    """Per (policy, scenario), the strict success of each training seed; notes on what was left
    out. No folder, or none of its manifests a seeds sweep: empty."""
    if sweeps_dir is None or not Path(sweeps_dir).is_dir():
        return {}, []
    notes: list[str] = []
    found: dict[tuple[str, str, str], tuple[str, float, int, str]] = {}  # -> written, rate, n, id
    for path in sorted(Path(sweeps_dir).glob("*.json")):
        m = _manifest(path)
        swept = list(m.get("swept") or [])
        seed_keys = [k for k in swept if k in SEED_KEYS]
        if not seed_keys:
            continue  # not a seeds sweep (the gap sweep): nothing about seeds to say
        sweep_id = str(m.get("sweep_id") or path.stem)
        why = None
        others = [k for k in swept if k not in CHOOSERS and k != seed_keys[0]]
        if others:
            why = f"it sweeps {others} besides {seed_keys[0]}"
        elif m.get("profile") != profile:
            why = f"profile {m.get('profile')!r}, the report's is {profile!r}"
        else:
            fixed = {
                k
                for p in m["points"]
                for k in (p.get("overrides") or {})
                if k not in CHOOSERS and k != seed_keys[0]
            }
            if fixed:
                why = f"its points also override {sorted(fixed)}: another recipe"
        if why:
            notes.append(f"{path}: seeds sweep {sweep_id} left out: {why}")
            continue
        for point in m["points"]:
            if point.get("status") not in ("ran", "skipped", "kept"):
                continue
            seed = json.dumps((point.get("overrides") or {}).get(seed_keys[0]))
            for data in (point.get("metrics") or {}).values():
                if not isinstance(data, dict) or not {"policy", "scenario"} <= data.keys():
                    continue
                if not isinstance(data.get("success_rate"), int | float):
                    continue
                key = (str(data["policy"]), str(data["scenario"]), seed)
                entry = (
                    str(m.get("written") or ""),
                    float(data["success_rate"]),
                    int(data.get("episodes") or 0),
                    sweep_id,
                )
                if key not in found or entry[0] >= found[key][0]:
                    found[key] = entry
    grouped: dict[tuple[str, str], list[tuple[str, tuple[str, float, int, str]]]] = {}
    for (policy, scenario, seed), entry in sorted(found.items()):
        grouped.setdefault((policy, scenario), []).append((seed, entry))
    out = {
        key: SeedRates(
            policy=key[0],
            scenario=key[1],
            seeds=tuple(s for s, _ in items),
            rates=tuple(e[1] for _, e in items),
            episodes=tuple(e[2] for _, e in items),
            sweeps=tuple(sorted({e[3] for _, e in items})),
        )
        for key, items in grouped.items()
    }
    return out, notes


def welch_difference(a: SeedRates, b: SeedRates) -> tuple[float, float, float]:
    """mean(a) - mean(b) and its Welch 95% interval (t at the Welch-Satterthwaite degrees of
    freedom, rounded down: conservative). NaN bounds when either has fewer than 2 seeds or
    neither varies across its seeds."""
    d = a.mean - b.mean
    if a.n < 2 or b.n < 2:
        return d, math.nan, math.nan
    va, vb = a.std**2 / a.n, b.std**2 / b.n
    se = math.sqrt(va + vb)
    if se == 0:
        return d, math.nan, math.nan
    df = (va + vb) ** 2 / (va**2 / (a.n - 1) + vb**2 / (b.n - 1))
    half = t95(max(1, math.floor(df))) * se
    return d, d - half, d + half
