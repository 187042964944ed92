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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from corract.report.load import ReportInputError
from corract.report.stats import t95
from corract.sweep import CHOOSERS, SEED_KEYS

# per-seed means beside the success rate (evaluation metrics.json keys): C2's MASD and RMS jerk
# (over the six joints) and C3's end-effector cluster divergence
SEED_METRICS = ("mean_masd_all_joints", "mean_rms_jerk_all_joints", "mean_divergence_ee")
# kept beside them: C6's relaxed success (grasped and stopped, MASD aside) per seed
SEED_VALUES = (*SEED_METRICS, "relaxed_success_rate")


def spread(values: tuple[float, ...]) -> tuple[float, float, float, float]:
    """Mean, std (ddof 1) and the 95% t interval of the mean of per-seed values (NaN for the
    std and interval of one seed)."""
    n, mean = len(values), float(np.mean(values))
    if n < 2:
        return mean, math.nan, math.nan, math.nan
    std = float(np.std(values, ddof=1))
    half = t95(n - 1) * std / math.sqrt(n)
    return mean, std, mean - half, mean + half


@dataclass(frozen=True)
class SeedRates:
    """One policy on one scenario: its strict success per training seed, and the per-seed values
    of SEED_VALUES in `values` (NaN where a metrics file lacks one)."""

    policy: str
    scenario: str
    seeds: tuple[str, ...]  # the seed values as the grid gives them (null: the profile's own)
    rates: tuple[float, ...]
    episodes: tuple[int, ...]
    sweeps: tuple[str, ...]
    values: dict[str, tuple[float, ...]] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.rates)

    @property
    def mean(self) -> float:
        return spread(self.rates)[0]

    @property
    def std(self) -> float:
        return spread(self.rates)[1]

    @property
    def ci(self) -> tuple[float, float]:
        """95% t interval of the mean across seeds (NaN for one seed)."""
        return spread(self.rates)[2:]

    def text(self) -> str:
        lo, hi = self.ci
        interval = f" [{100 * lo:.1f}, {100 * hi:.1f}]" if self.n > 1 else ""
        return f"{100 * self.mean:.1f}%{interval} over {self.n} seed(s)"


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
    # (policy, scenario, seed) -> (written, rate, episodes, sweep id, SEED_VALUES' values)
    found: dict[tuple[str, str, str], tuple[str, float, int, str, tuple[float, ...]]] = {}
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
                    tuple(_number(data.get(m)) for m in SEED_VALUES),
                )
                if key not in found or entry[0] >= found[key][0]:
                    found[key] = entry
    grouped: dict[tuple[str, str], list[tuple[str, tuple]]] = {}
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
            values={m: tuple(e[4][i] for _, e in items) for i, m in enumerate(SEED_VALUES)},
        )
        for key, items in grouped.items()
    }
    return out, notes


def _number(value: object) -> float:
    return float(value) if isinstance(value, int | float) else math.nan


def welch(
    a: tuple[float, ...], b: tuple[float, ...], factor: float = 1.0
) -> tuple[float, float, float]:
    """mean(a) - factor * mean(b) over per-seed values, and its Welch 95% interval (t at the
    Welch-Satterthwaite degrees of freedom, rounded down: conservative). NaN bounds when either
    has fewer than 2 seeds, a value is missing, or neither varies across its seeds."""
    d = float(np.mean(a)) - factor * float(np.mean(b))
    if len(a) < 2 or len(b) < 2 or not np.isfinite([*a, *b]).all():
        return d, math.nan, math.nan
    va = float(np.var(a, ddof=1)) / len(a)
    vb = factor**2 * float(np.var(b, ddof=1)) / len(b)
    se = math.sqrt(va + vb)
    if se == 0:
        return d, math.nan, math.nan
    df = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1))
    half = t95(max(1, math.floor(df))) * se
    return d, d - half, d + half


def welch_difference(a: SeedRates, b: SeedRates) -> tuple[float, float, float]:
    """mean(a) - mean(b) of per-seed strict success and its Welch 95% interval (`welch`)."""
    return welch(a.rates, b.rates)
