"""The report across training seeds (corract/report/seeds.py): which sweep manifests count, the
per-seed rates, and C1 decided by the spread across seeds where a seeds sweep covers a pair."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from corract.report.claims import INCONCLUSIVE, NOT_REPRODUCED, REPRODUCES, c1, c2, c3, c4, c5, c6
from corract.report.load import ReportInputError
from corract.report.paper import MAIN_SCENARIOS
from corract.report.seeds import SEED_VALUES, SeedRates, load_seed_sweeps, welch, welch_difference


def _point(seed, rates: dict[str, float], status="ran", scenario="standard", **extra) -> dict:
    metrics = {
        f"results/eval/{p}-{scenario}/metrics.json": {
            "policy": p, "scenario": scenario, "success_rate": r, "episodes": 20
        }
        for p, r in rates.items()
    }  # fmt: skip
    metrics["models/dp.json"] = {"policy": "dp", "val_loss": 0.1}  # no success_rate: not a row
    overrides = {"eval.policies": sorted(rates), "train.seed": seed, **extra}
    return {"status": status, "overrides": overrides, "metrics": metrics}


def _manifest(root: Path, sweep_id: str, points: list[dict], swept=("train.seed",), **kw) -> None:
    body = {"sweep_id": sweep_id, "profile": "cpu", "swept": list(swept), "points": points, **kw}
    (root / f"{sweep_id}.json").write_text(json.dumps(body))


def test_seed_rates_come_from_the_seeds_sweeps_only(tmp_path: Path) -> None:
    _manifest(
        tmp_path,
        "seeds-standard-1",
        [
            _point(None, {"act": 0.65, "corract": 0.70}),
            _point(1, {"act": 0.60, "corract": 0.75}),
            _point(2, {"act": 0.70, "corract": 0.90}),
            _point(3, {"act": 0.0, "corract": 0.0}, status="failed"),  # no row
        ],
        written="2026-12-22T14:00:00",
    )
    # an older sweep sharing the null point with other numbers: the newest manifest wins
    _manifest(tmp_path, "seeds-0", [_point(None, {"act": 0.1})], written="2026-01-01T00:00:00")
    _manifest(tmp_path, "gap-1", [_point(None, {"corract": 0.2})], swept=("data.pair_gap",))
    _manifest(tmp_path, "seeds-long", [_point(1, {"act": 0.9}, **{"train.max_steps": 9000})])
    _manifest(tmp_path, "seeds-paper", [_point(1, {"act": 0.9})], profile="paper")
    seeds, notes = load_seed_sweeps(tmp_path, "cpu")
    assert sorted(seeds) == [("act", "standard"), ("corract", "standard")]
    act, ours = seeds[("act", "standard")], seeds[("corract", "standard")]
    assert act.seeds == ("1", "2", "null") and act.rates == (0.60, 0.70, 0.65)
    assert ours.rates == (0.75, 0.90, 0.70) and ours.sweeps == ("seeds-standard-1",)
    assert math.isclose(act.mean, 0.65) and math.isclose(act.std, 0.05)
    lo, hi = act.ci  # t(0.975, 2) = 4.303
    assert math.isclose(hi - lo, 2 * 4.303 * 0.05 / math.sqrt(3), rel_tol=1e-9)
    left_out = " ".join(notes)
    assert "seeds-long" in left_out and "train.max_steps" in left_out
    assert "seeds-paper" in left_out and "gap-1" not in left_out  # not a seeds sweep: silent


def test_a_seeds_sweep_split_by_policy_counts_with_its_kept_points(tmp_path: Path) -> None:
    """sweeps/seeds.yaml: one policy per point (eval.policies swept beside train.seed); a point
    kept from an earlier run counts, one not yet ended does not; sweeping another key beside the
    seed is another recipe, left out with a note."""
    swept = ("eval.policies", "train.seed")
    _manifest(
        tmp_path,
        "seeds-1",
        [
            _point(None, {"act": 0.65}, status="kept"),
            _point(1, {"act": 0.80}),
            _point(None, {"corract": 0.70}),
            _point(1, {"corract": 0.55}, status="kept"),
        ],
        swept=swept,
    )
    _manifest(
        tmp_path, "seeds-gap", [_point(1, {"act": 0.1}, **{"data.pair_gap": 3})],
        swept=("train.seed", "data.pair_gap"),
    )  # fmt: skip
    seeds, notes = load_seed_sweeps(tmp_path, "cpu")
    assert seeds[("act", "standard")].rates == (0.80, 0.65)  # seeds "1", "null"
    assert seeds[("corract", "standard")].rates == (0.55, 0.70)
    assert len(notes) == 1 and "seeds-gap" in notes[0] and "data.pair_gap" in notes[0]


def test_no_sweeps_folder_is_no_seeds_and_a_bad_manifest_is_named(tmp_path: Path) -> None:
    assert load_seed_sweeps(tmp_path / "none", "cpu") == ({}, [])
    (tmp_path / "seeds-x.json").write_text("{not json")
    with pytest.raises(ReportInputError, match=r"seeds-x\.json: not valid JSON"):
        load_seed_sweeps(tmp_path, "cpu")


def _rates(policy: str, *rates: float, scenario="standard", **values) -> SeedRates:
    n = len(rates)
    return SeedRates(policy, scenario, tuple(map(str, range(n))), rates, (20,) * n, ("s",),
                     {k: tuple(v) for k, v in values.items()})  # fmt: skip


def test_welch_difference_of_seed_means() -> None:
    a, b = _rates("corract", 0.8, 0.85, 0.9), _rates("act", 0.5, 0.6, 0.55)
    d, lo, hi = welch_difference(a, b)
    assert math.isclose(d - lo, hi - d)
    se = math.sqrt(0.05**2 / 3 + 0.05**2 / 3)  # equal spreads: df = 4, t = 2.776
    assert math.isclose(d, 0.3) and math.isclose(hi - d, 2.776 * se, rel_tol=1e-9)
    assert math.isnan(welch_difference(a, _rates("act", 0.5))[1])  # one seed: no interval
    assert math.isnan(welch_difference(_rates("x", 0.5, 0.5), _rates("y", 0.4, 0.4))[1])


def test_c1_uses_the_spread_across_seeds_where_a_sweep_covers_the_pair() -> None:
    """No single-run evaluations at all: the parts come from the seeds alone, and the pairs the
    sweep lacks (dp, other scenarios) stay missing."""
    seeds = {("corract", "standard"): _rates("corract", 0.8, 0.85, 0.9)}
    seeds[("act", "standard")] = _rates("act", 0.5, 0.6, 0.55)
    v = c1({}, seeds)
    (part,) = v.parts
    assert part.label == "standard: corract > act (across seeds)" and part.status == REPRODUCES
    assert v.status == INCONCLUSIVE and "dp on standard" in v.missing
    seeds[("act", "standard")] = _rates("act", 0.75, 0.95, 0.85)  # overlapping spread
    assert c1({}, seeds).parts[0].status == INCONCLUSIVE
    seeds[("corract", "standard")] = _rates("corract", 0.3, 0.35, 0.4)  # far below act's
    assert c1({}, seeds).parts[0].status == NOT_REPRODUCED
    seeds[("act", "standard")] = _rates("act", 0.5)  # one seed of act: no seed comparison
    assert c1({}, seeds).parts == [] and "act on standard" in c1({}, seeds).missing


def test_the_metrics_files_per_seed_values_are_kept(tmp_path: Path) -> None:
    point = _point(1, {"corract": 0.7})
    data = point["metrics"]["results/eval/corract-standard/metrics.json"]
    data.update(mean_masd_all_joints=0.04, mean_divergence_ee=0.005)  # no jerk in this file
    _manifest(tmp_path, "seeds-v", [point, _point(2, {"corract": 0.6})])
    (r,) = load_seed_sweeps(tmp_path, "cpu")[0].values()
    assert set(r.values) == set(SEED_VALUES) and r.values["mean_masd_all_joints"][0] == 0.04
    assert math.isnan(r.values["mean_rms_jerk_all_joints"][0])
    assert math.isnan(welch(r.values["mean_rms_jerk_all_joints"], (0.1, 0.2))[1])  # missing


def test_c2_to_c5_use_the_seeds_where_a_sweep_covers_them() -> None:
    """MASD and jerk (C2), the pooled cluster divergence (C3), Monte Carlo success (C4) and the
    grayscale region (C5) are judged by their per-seed values wherever corract and act have 2 or
    more seeds; a factor applies to DP's 'far below'."""
    low, high = (0.02, 0.025, 0.03), (0.08, 0.09, 0.1)
    seeds = {}
    for s in MAIN_SCENARIOS:
        for policy, v in (("corract", low), ("act", high)):
            seeds[(policy, s)] = _rates(policy, 0.5, 0.6, 0.7, scenario=s,
                                        mean_masd_all_joints=v, mean_rms_jerk_all_joints=v,
                                        mean_divergence_ee=v)  # fmt: skip
    v2 = c2({}, seeds)
    assert len(v2.parts) == 10 and {p.status for p in v2.parts} == {REPRODUCES}
    assert v2.status == INCONCLUSIVE and "dp on standard" in v2.missing  # no dp seeds, no runs
    seeds[("dp", "standard")] = _rates("dp", 0.0, 0.0, mean_masd_all_joints=(0.02, 0.021),
                                       mean_rms_jerk_all_joints=(0.02, 0.021))  # fmt: skip
    far = [p for p in c2({}, seeds).parts if p.label.startswith("standard: MASD corract < dp")]
    assert far[0].status == NOT_REPRODUCED  # about corract's: not 2x, not 'far below'
    v3 = c3({}, seeds)
    assert [p.label for p in v3.parts] == ["pooled: corract tighter (across seeds)"]
    assert v3.status == REPRODUCES
    del seeds[("act", "target_maneuver")]  # a main scenario without act's seeds: the runs decide
    assert c3({}, seeds).parts == []
    seeds[("corract", "monte_carlo")] = _rates("corract", 0.04, 0.08, 0.0, scenario="monte_carlo")
    (part,) = c4({}, seeds).parts
    assert part.label == "monte_carlo (across seeds)" and part.status == NOT_REPRODUCED
    seeds[("corract", "monte_carlo")] = _rates("corract", 0.7, 0.95, 0.8, scenario="monte_carlo")
    assert c4({}, seeds).parts[0].status == INCONCLUSIVE
    seeds[("corract", "grayscale")] = _rates("corract", 0.8, 0.85, 0.9, scenario="grayscale")
    seeds[("act", "grayscale")] = _rates("act", 0.2, 0.25, 0.3, scenario="grayscale")
    (part,) = c5({}, seeds).parts
    assert part.label == "grayscale: corract > act (across seeds)" and part.status == REPRODUCES


def test_c6_pools_dps_episodes_over_its_seeds() -> None:
    """Counts per seed from its strict and relaxed rates: 3 seeds of 20 episodes with 6, 4 and 8
    relaxed successes of which 1, 0 and 1 strict: 16 of 18 lost to MASD per scenario (above 50%:
    reproduces); where a seed lacks its relaxed rate, the pipeline's run decides (here: none)."""
    relaxed = {"relaxed_success_rate": (0.3, 0.2, 0.4)}
    seeds = {("dp", s): _rates("dp", 0.05, 0, 0.05, scenario=s, **relaxed) for s in MAIN_SCENARIOS}
    v = c6({}, seeds)
    assert v.status == REPRODUCES and len(v.evidence) == len(MAIN_SCENARIOS)
    assert v.evidence[0] == (
        "standard (3 seeds): strict 3.3% [0.9, 11.4] (2/60), relaxed 30.0% [19.9, 42.5] (18/60); "
        "lost to oscillation 16"
    )
    assert v.parts[0].detail.startswith("relaxed successes failing on MASD: 88.9%")  # 80 of 90
    none = {k: _rates("dp", 0, 0, scenario=k[1], relaxed_success_rate=(0, 0)) for k in seeds}
    assert c6({}, none).parts[0].status == NOT_REPRODUCED  # 0 of 200 relaxed: fails by aim
    seeds[("dp", "standard")] = _rates("dp", 0.05, 0.0, 0.05)  # no relaxed rates in its files
    assert "dp on standard" in c6({}, seeds).missing
