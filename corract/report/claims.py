"""Verdicts on the paper's claims C1-C6, computed from the eval rows with their uncertainty.

Every verdict is one of: "reproduces", "does not reproduce", "inconclusive (<why>)", "not
evaluated (<why>)". A claim made of several comparisons (C1, C2: every scenario, every baseline)
reproduces when every comparison does; one comparison that contradicts it with confidence makes
it "does not reproduce" (a counterexample is enough, whatever else is missing); otherwise missing
comparisons or undecided ones make it inconclusive. Rates are compared by Newcombe's 95% interval
of their difference (from the Wilson intervals), means by the 95% interval of their ratio.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from corract.report.load import EvalRun
from corract.report.paper import MAIN_SCENARIOS, paper_relaxed, paper_success, policy_order
from corract.report.seeds import SeedRates, SeedRuns, spread, welch, welch_difference
from corract.report.stats import Mean, Rate, mean_interval, newcombe_difference, ratio_interval
from corract.report.tables import joint_mean, rate

REPRODUCES = "reproduces"
NOT_REPRODUCED = "does not reproduce"
INCONCLUSIVE = "inconclusive"
NOT_EVALUATED = "not evaluated"

FAR_FACTOR = 2.0  # C2: "far below" DP: DP's mean at least this many times corract's (95%)
HIGH_SUCCESS = 0.8  # C4: "high success": the Monte Carlo success rate at least this (95%)
MOSTLY = 0.5  # C6: "rather than": more than half of DP's relaxed successes fail on MASD (95%)

Runs = dict[tuple[str, str], EvalRun]


@dataclass
class Part:
    label: str
    status: str
    detail: str
    reason: str = ""


@dataclass
class Verdict:
    claim: str
    statement: str
    method: str
    status: str = NOT_EVALUATED
    reason: str = ""
    parts: list[Part] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    evidence: list[str] = field(default_factory=list)

    @property
    def text(self) -> str:
        return f"{self.status} ({self.reason})" if self.reason else self.status

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "verdict": self.text}


def compare_rates(label: str, a: Rate, b: Rate) -> Part:
    """Part 'a's rate is higher than b's'."""
    d, lo, hi = newcombe_difference(a, b)
    detail = (
        f"{a.text()} vs {b.text()}: difference {100 * d:+.1f} pp [{100 * lo:+.1f}, {100 * hi:+.1f}]"
    )
    if lo > 0:
        return Part(label, REPRODUCES, detail)
    if hi < 0:
        return Part(label, NOT_REPRODUCED, detail)
    overlap = a.ci[0] <= b.ci[1] and b.ci[0] <= a.ci[1]
    return Part(
        label,
        INCONCLUSIVE,
        detail,
        "intervals overlap" if overlap else "difference's interval includes 0",
    )


def compare_means(
    label: str, high: Mean, low: Mean, factor: float = 1.0, names: tuple[str, str] = ("", "")
) -> Part:
    """Part 'low's mean is below high's (by `factor` at least)': the ratio high / low > factor.

    `names`: what `high` and `low` are (e.g. ("act", "corract")), for the detail text."""
    r, lo, hi = ratio_interval(high, low)
    a, b = (f"{n} " if n else "" for n in names)
    detail = f"{a}{high.text()} vs {b}{low.text()}"
    if not math.isfinite(r):
        return Part(label, INCONCLUSIVE, detail, "a mean is not positive")
    detail += f": ratio x{r:.3g}"
    if not math.isfinite(lo):
        return Part(label, INCONCLUSIVE, detail, "too few episodes for an interval")
    detail += f" [{lo:.3g}, {hi:.3g}]" + (f", needed > x{factor:g}" if factor != 1.0 else "")
    if lo > factor:
        return Part(label, REPRODUCES, detail)
    if hi < factor:
        return Part(label, NOT_REPRODUCED, detail)
    return Part(label, INCONCLUSIVE, detail, f"ratio interval includes x{factor:g}")


def missing_text(items: list[str]) -> str:
    """ "corract on standard", "corract on low_light", "dp on standard" -> "corract on standard,
    low_light; dp on standard" (every main scenario: "on all five main scenarios")."""
    groups: dict[str, list[str]] = {}
    for item in items:
        what, _, where = item.partition(" on ")
        groups.setdefault(what, []).append(where)
    parts = []
    for what, where in groups.items():
        if set(where) == set(MAIN_SCENARIOS) and len(where) == len(MAIN_SCENARIOS):
            parts.append(f"{what} on all five main scenarios")
        else:
            parts.append(f"{what} on {', '.join(w for w in where if w)}" if any(where) else what)
    return "; ".join(parts)


def combine(v: Verdict) -> Verdict:
    """Status and reason of a many-part claim (see the module docstring)."""
    against = [p.label for p in v.parts if p.status == NOT_REPRODUCED]
    undecided = [p for p in v.parts if p.status == INCONCLUSIVE]
    if against:
        v.status, v.reason = (
            NOT_REPRODUCED,
            f"contradicted by {len(against)} of {len(v.parts)}: " + ", ".join(against),
        )
    elif not v.parts:
        v.status, v.reason = (
            NOT_EVALUATED,
            f"missing: {missing_text(v.missing)}" if v.missing else "no data",
        )
    elif undecided or v.missing:
        by_reason: dict[str, list[str]] = {}
        for p in undecided:
            by_reason.setdefault(p.reason, []).append(p.label)
        reasons = [f"{r}: {', '.join(labels)}" for r, labels in by_reason.items()]
        if v.missing:
            reasons.append(f"missing: {missing_text(v.missing)}")
        v.status, v.reason = INCONCLUSIVE, "; ".join(reasons)
    else:
        v.status, v.reason = REPRODUCES, ""
    return v


def _need(runs: Runs, pairs: list[tuple[str, str]], v: Verdict) -> bool:
    gone = [f"{p} on {s}" for p, s in pairs if (p, s) not in runs]
    v.missing += [g for g in gone if g not in v.missing]
    return not gone


# ---------------------------------------------------------------------- C1 .. C6
def _seed_part(label: str, detail: str, lo: float, hi: float) -> Part:
    """A comparison across seeds decided by its difference's interval [lo, hi] (NaN: none)."""
    if not math.isfinite(lo):
        return Part(label, INCONCLUSIVE, detail, "no spread across seeds to bound the difference")
    if lo > 0:
        return Part(label, REPRODUCES, detail)
    if hi < 0:
        return Part(label, NOT_REPRODUCED, detail)
    return Part(label, INCONCLUSIVE, detail, "difference's interval across seeds includes 0")


def compare_seeds(label: str, a: SeedRates, b: SeedRates) -> Part:
    """Part 'a's mean strict success across its training seeds is higher than b's' (Welch)."""
    d, lo, hi = welch_difference(a, b)
    detail = (
        f"corract {a.text()} vs {b.policy} {b.text()}: difference {100 * d:+.1f} pp "
        f"[{100 * lo:+.1f}, {100 * hi:+.1f}] (per seed: "
        f"{', '.join(f'{100 * r:.0f}' for r in a.rates)} vs "
        f"{', '.join(f'{100 * r:.0f}' for r in b.rates)}%)"
    )
    return _seed_part(label, detail, lo, hi)


def compare_seed_values(
    label: str,
    high: tuple[float, ...],
    low: tuple[float, ...],
    factor: float = 1.0,
    names: tuple[str, str] = ("", ""),
) -> Part:
    """Part 'low's mean across seeds is below high's (by `factor`)': Welch's 95% interval of
    mean(high) - factor * mean(low) above 0."""
    d, lo, hi = welch(high, low, factor)
    per = "; ".join(
        f"{n} {', '.join(f'{x:.3g}' for x in xs)}" for n, xs in zip(names, (high, low), strict=True)
    )
    times = f"{factor:g} x " if factor != 1.0 else ""
    detail = (
        f"mean {names[0]} - {times}{names[1]}: {d:+.3g} [{lo:+.3g}, {hi:+.3g}] (per seed: {per})"
    )
    return _seed_part(label, detail, lo, hi)


def _seed_pair(
    seeds: SeedRuns | None, a: tuple[str, str], b: tuple[str, str], *metrics: str
) -> tuple | None:
    """Both (policy, scenario) with at least 2 training seeds and every seed's `metrics` (keys
    of SeedRates.values; none: the success rate): their SeedRates, else None."""
    pair = [(seeds or {}).get(a), (seeds or {}).get(b)]
    if any(r is None or r.n < 2 for r in pair):
        return None
    for r in pair:
        if not all(np.isfinite(r.values.get(m, [math.nan])).all() for m in metrics):
            return None  # a manifest without these values: the pipeline's run decides
    return tuple(pair)


def c1(runs: Runs, seeds: SeedRuns | None = None) -> Verdict:
    v = Verdict(
        "C1",
        "corract succeeds more often than ACT and DP in all five scenarios under the MASD limits",
        "strict success (grasp, stop, MASD J1/J2 within the limits) of corract vs each baseline "
        "per scenario; Newcombe 95% interval of the difference above 0; where a seeds sweep "
        "trained both with at least 2 seeds (results/sweeps), the Welch 95% interval of the "
        "difference of their mean per-seed success instead",
    )
    seeds = seeds or {}
    for s in MAIN_SCENARIOS:
        for other in ("act", "dp"):
            ours, theirs = seeds.get(("corract", s)), seeds.get((other, s))
            if ours is not None and theirs is not None and min(ours.n, theirs.n) >= 2:
                label = f"{s}: corract > {other} (across seeds)"
                v.parts.append(compare_seeds(label, ours, theirs))
            elif _need(runs, [("corract", s), (other, s)], v):
                part = compare_rates(
                    f"{s}: corract > {other}", rate(runs[("corract", s)]), rate(runs[(other, s)])
                )
                v.parts.append(part)
    return combine(v)


def c2(runs: Runs, seeds: SeedRuns | None = None) -> Verdict:
    v = Verdict(
        "C2",
        "corract's MASD and RMS jerk are below ACT's and far below DP's",
        f"per scenario, per-episode MASD and RMS jerk (mean over the six joints); ratio of the "
        f"baseline's mean to corract's, 95% delta-method interval: above 1 for ACT, above "
        f"x{FAR_FACTOR:g} for DP ('far below'); where a seeds sweep trained both with at least 2 "
        f"seeds, the Welch 95% interval of mean(baseline) - factor x mean(corract) over the "
        f"per-seed means above 0 instead",
    )
    for s in MAIN_SCENARIOS:
        for other, factor in (("act", 1.0), ("dp", FAR_FACTOR)):
            keys = ("mean_masd_all_joints", "mean_rms_jerk_all_joints")
            pair = _seed_pair(seeds, ("corract", s), (other, s), *keys)
            if pair is not None:
                for metric, name in (("masd", "MASD"), ("rms_jerk", "jerk")):
                    key = f"mean_{metric}_all_joints"
                    v.parts.append(
                        compare_seed_values(
                            f"{s}: {name} corract < {other} (across seeds)",
                            pair[1].values[key], pair[0].values[key], factor, (other, "corract"),
                        )
                    )  # fmt: skip
                continue
            if not _need(runs, [("corract", s), (other, s)], v):
                continue
            for metric, name in (("masd", "MASD"), ("rms_jerk", "jerk")):
                ours = mean_interval(joint_mean(runs[("corract", s)], metric))
                theirs = mean_interval(joint_mean(runs[(other, s)], metric))
                v.parts.append(
                    compare_means(
                        f"{s}: {name} corract < {other}", theirs, ours, factor, (other, "corract")
                    )
                )
    return combine(v)


def c3(runs: Runs, seeds: SeedRuns | None = None) -> Verdict:
    v = Verdict(
        "C3",
        "corract's trajectory clusters are tighter than ACT's",
        "cluster divergence in end-effector space (m; mean distance of every predicted point from "
        "the mean prediction for its step, time-averaged; per episode), pooled over the main "
        "scenarios both policies ran; ratio ACT / corract, 95% interval above 1; where a seeds "
        "sweep trained both with at least 2 seeds on every main scenario, each seed's mean over "
        "those scenarios, Welch 95% interval of ACT - corract above 0 instead",
    )
    pairs = [
        _seed_pair(seeds, ("act", s), ("corract", s), "mean_divergence_ee") for s in MAIN_SCENARIOS
    ]
    if all(p is not None for p in pairs):
        per_seed = {
            i: tuple(np.mean([p[i].values["mean_divergence_ee"] for p in pairs], axis=0))
            for i in (0, 1)
        }  # scenarios' equal episode counts: the mean of their means is the pooled mean
        v.parts = [
            compare_seed_values("pooled: corract tighter (across seeds)", per_seed[0],
                                per_seed[1], names=("act", "corract"))
        ]  # fmt: skip
        return combine(v)
    pooled: dict[str, list[np.ndarray]] = {"act": [], "corract": []}
    for s in MAIN_SCENARIOS:
        if not _need(runs, [("corract", s), ("act", s)], v):
            continue
        cols = {p: runs[(p, s)].column("divergence_ee") for p in ("act", "corract")}
        if any(c is None for c in cols.values()):
            v.missing.append(f"divergence_ee on {s}")
            continue
        for p, c in cols.items():
            pooled[p].append(c)
        act, ours = mean_interval(cols["act"]), mean_interval(cols["corract"])
        part = compare_means(f"{s}: corract tighter", act, ours, names=("act", "corract"))
        why = f" ({part.reason})" if part.reason else ""
        v.evidence.append(f"{part.label}: {part.status}{why}; {part.detail}")
    if not pooled["act"]:
        v.status = NOT_EVALUATED
        v.reason = f"missing: {missing_text(v.missing)}" if v.missing else "no data"
        return v
    act, ours = (mean_interval(np.concatenate(pooled[p])) for p in ("act", "corract"))
    part = compare_means("pooled: corract tighter", act, ours, names=("act", "corract"))
    v.parts = [part]
    v.status, v.reason = part.status, part.reason
    return v


def _grid_cells(run: EvalRun, threshold: float = 0.5) -> tuple[int, int]:
    """(cells whose success rate >= threshold, cells)."""
    by_cell = run.episodes.groupby("cell")["success"].mean()
    return int((by_cell >= threshold).sum()), len(by_cell)


def c4(runs: Runs, seeds: SeedRuns | None = None) -> Verdict:
    v = Verdict(
        "C4",
        "Monte Carlo: corract succeeds with high probability from nearly all arm starts",
        f"corract's strict success over the whole Monte Carlo grid of arm starts (every cell "
        f"weighted by its episodes); reproduces when the 95% Wilson interval lies above "
        f"{HIGH_SUCCESS:.0%}, does not when it lies below",
    )
    ours = (seeds or {}).get(("corract", "monte_carlo"))
    if ours is not None and ours.n >= 2:
        _, _, lo, hi = spread(ours.rates)
        per = ", ".join(f"{100 * r:.0f}" for r in ours.rates)
        detail = f"{ours.text()} (per seed: {per}%) vs {HIGH_SUCCESS:.0%}"
        status = REPRODUCES if lo >= HIGH_SUCCESS else NOT_REPRODUCED if hi < HIGH_SUCCESS else ""
        why = "" if status else f"interval across seeds includes {HIGH_SUCCESS:.0%}"
        v.parts.append(Part("monte_carlo (across seeds)", status or INCONCLUSIVE, detail, why))
        return combine(v)
    if not _need(runs, [("corract", "monte_carlo")], v):
        return combine(v)
    run = runs[("corract", "monte_carlo")]
    r = rate(run)
    lo, hi = r.ci
    good, cells = _grid_cells(run)
    v.evidence.append(f"corract: {r.text()}; cells with success >= 50%: {good}/{cells}")
    if ("act", "monte_carlo") in runs:
        a = runs[("act", "monte_carlo")]
        g, c = _grid_cells(a)
        v.evidence.append(f"act (context): {rate(a).text()}; cells with success >= 50%: {g}/{c}")
    detail = f"{r.text()} vs {HIGH_SUCCESS:.0%}"
    if lo >= HIGH_SUCCESS:
        v.parts.append(Part("monte_carlo", REPRODUCES, detail))
    elif hi < HIGH_SUCCESS:
        v.parts.append(Part("monte_carlo", NOT_REPRODUCED, detail))
    else:
        v.parts.append(
            Part("monte_carlo", INCONCLUSIVE, detail, f"interval includes {HIGH_SUCCESS:.0%}")
        )
    return combine(v)


def c5(runs: Runs, seeds: SeedRuns | None = None) -> Verdict:
    v = Verdict(
        "C5",
        "grayscale: corract keeps a larger successful region than ACT",
        "the successful region is the share of the (offset x speed) grid the policy succeeds on "
        "(with equal episodes per cell: the strict success rate over the grid); corract vs ACT "
        "by Newcombe's 95% interval of the difference",
    )
    pair = _seed_pair(seeds, ("corract", "grayscale"), ("act", "grayscale"))
    if pair is not None:
        v.parts.append(compare_seeds("grayscale: corract > act (across seeds)", *pair))
        return combine(v)
    if not _need(runs, [("corract", "grayscale"), ("act", "grayscale")], v):
        return combine(v)
    for p in ("corract", "act"):
        g, c = _grid_cells(runs[(p, "grayscale")])
        v.evidence.append(f"{p}: cells with success >= 50%: {g}/{c}")
    v.parts.append(
        compare_rates(
            "grayscale: corract > act",
            rate(runs[("corract", "grayscale")]),
            rate(runs[("act", "grayscale")]),
        )
    )
    return combine(v)


def _dp_counts(runs: Runs, seeds: SeedRuns, s: str) -> tuple[str, int, int, int] | None:
    """DP on scenario s: (label, strict, relaxed, episodes), summed over its training seeds where a
    seeds sweep has 2 or more with relaxed rates, else from the pipeline's run (None: neither)."""
    r = seeds.get(("dp", s))
    relaxed = r.values.get("relaxed_success_rate", (math.nan,)) if r is not None else ()
    if r is not None and r.n >= 2 and np.isfinite(relaxed).all():
        count = [round(x * e) for x, e in zip(r.rates, r.episodes, strict=True)]
        loose = [round(x * e) for x, e in zip(relaxed, r.episodes, strict=True)]
        return f"{s} ({r.n} seeds)", sum(count), sum(loose), sum(r.episodes)
    if ("dp", s) not in runs:
        return None
    e = runs[("dp", s)].episodes
    return s, int(e["success"].sum()), int(e["relaxed_success"].sum()), len(e)


def c6(runs: Runs, seeds: SeedRuns | None = None) -> Verdict:
    v = Verdict(
        "C6",
        "DP fails by oscillation rather than by aim (relaxed vs strict success)",
        f"pooled over DP's main scenarios (and its training seeds where a seeds sweep has 2 or "
        f"more): of the episodes DP grasps and stops the target in (relaxed success), the share "
        f"that fails the MASD criterion (strict failure); reproduces when its 95% Wilson interval "
        f"lies above {MOSTLY:.0%}",
    )
    counts = {s: _dp_counts(runs, seeds or {}, s) for s in MAIN_SCENARIOS}
    present = [s for s, c in counts.items() if c is not None]
    v.missing += [f"dp on {s}" for s in MAIN_SCENARIOS if s not in present]
    if not present:
        return combine(v)
    relaxed = osc = n = 0
    for s in present:
        label, k_s, k_r, k_n = counts[s]
        k_o = k_r - k_s  # strict success implies relaxed (sim/task.py): the rest failed MASD
        relaxed, osc, n = relaxed + k_r, osc + k_o, n + k_n
        v.evidence.append(
            f"{label}: strict {Rate(k_s, k_n).text()}, relaxed {Rate(k_r, k_n).text()}; "
            f"lost to oscillation {k_o}"
        )
    r_relaxed = Rate(relaxed, n)
    if relaxed == 0:
        detail = f"relaxed success {r_relaxed.text()}: DP never grasps and stops the target"
        if r_relaxed.ci[1] < MOSTLY:
            v.parts.append(Part("dp", NOT_REPRODUCED, detail + ": its failures are by aim"))
        else:
            v.parts.append(Part("dp", INCONCLUSIVE, detail, "too few episodes"))
    else:
        share = Rate(osc, relaxed)
        detail = (
            f"relaxed successes failing on MASD: {share.text()}; relaxed success {r_relaxed.text()}"
        )
        lo, hi = share.ci
        if lo > MOSTLY:
            v.parts.append(Part("dp", REPRODUCES, detail))
        elif hi < MOSTLY:
            v.parts.append(Part("dp", NOT_REPRODUCED, detail))
        else:
            v.parts.append(Part("dp", INCONCLUSIVE, detail, f"interval includes {MOSTLY:.0%}"))
    v = combine(v)
    if (
        v.status == INCONCLUSIVE
        and v.missing
        and len(v.parts) == 1
        and v.parts[0].status != INCONCLUSIVE
    ):
        # the pooled test was decided on the scenarios present: say so rather than hide it
        v.reason = (
            f"{v.parts[0].status} on {', '.join(present)}; missing: {missing_text(v.missing)}"
        )
    return v


CLAIMS = (c1, c2, c3, c4, c5, c6)


def evaluate_claims(runs: Runs, seeds: SeedRuns | None = None) -> list[Verdict]:
    """C1-C6, each across training seeds where `seeds` (corract.report.seeds) covers it."""
    return [claim(runs, seeds) for claim in CLAIMS]


# ---------------------------------------------------------------------- competence
def competence(runs: Runs, scenario: str = "standard") -> list[Part]:
    """Each policy's success on `scenario` against the paper's own rate for it: strict where the
    paper gives one, else relaxed (DP). A verdict between policies that succeed far less often
    than the paper's speaks to the training and the bench here, not to the method, so the
    report says so next to the verdicts."""
    out = []
    for policy in policy_order({p for p, s in runs if s == scenario}):
        run = runs[(policy, scenario)]
        paper, column, kind = paper_success(policy, scenario), "success", "strict"
        if paper is None:
            paper, column, kind = paper_relaxed(policy, scenario), "relaxed_success", "relaxed"
        if paper is None:
            continue
        r = rate(run, column)
        lo, hi = r.ci
        detail = f"{kind} {r.text()} vs the paper's {paper:g}%"
        if hi < paper / 100:
            out.append(Part(policy, "below the paper's", detail))
        elif lo > paper / 100:
            out.append(Part(policy, "above the paper's", detail))
        else:
            out.append(Part(policy, "as the paper's", detail, "the interval includes it"))
    return out
