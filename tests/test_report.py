"""`corract report` and `corract compare` on synthetic eval folders written by the real writers.

Every folder is made as `corract eval` makes it: `corract.evaluate.episode_row` turns a synthetic
`corract.rollout.Trace` into a row and its kept trace, `pipeline.commands.eval._write_outputs`
writes episodes.parquet, metrics.json and traces/. Only the first two episodes of a folder are
rolled through episode_row (they keep traces); the others are copies of its row with the
designed outcome (success, MASD, jerk, divergence) set, so every column is the real one.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from corract.compose import compose_params
from corract.config import EvalConfig
from corract.evaluate import EvalSpec, episode_row, summarize
from corract.report import ReportInputError, build_report
from corract.report.claims import (
    INCONCLUSIVE,
    NOT_EVALUATED,
    NOT_REPRODUCED,
    REPRODUCES,
    competence,
    evaluate_claims,
)
from corract.report.load import load_eval_dir
from corract.report.stats import t95
from sim.config import SimConfig
from tests.report_data import (
    DESIGN,
    JOINT_WEIGHTS,
    MAIN,
    N,
    _trace,
    grid_outcomes,
    main_outcomes,
    write_eval_dir,
)


@pytest.fixture(scope="module")
def model():
    from corract.spacecraft import ArmModel
    from sim.geometry import ARM_URDF

    return ArmModel.from_urdf(ARM_URDF)


@pytest.fixture(scope="module")
def eval_dir(tmp_path_factory, model) -> Path:
    root = tmp_path_factory.mktemp("eval")
    for policy, d in DESIGN.items():
        for s in MAIN:
            oc = main_outcomes(policy, d["strict"], d["relaxed"], d["masd"], d["jerk"], d["div"])
            write_eval_dir(root, model, policy, s, oc)
    mc = {"corract": (2, lambda c, s: c * 2 + s >= 2), "act": (1, lambda c, s: c < 5)}
    gray = {"corract": lambda c, s: c < 15, "act": lambda c, s: c < 3}
    for policy in ("corract", "act"):
        per, ok = mc[policy]
        write_eval_dir(
            root, model, policy, "monte_carlo", grid_outcomes(25, per, ok, DESIGN[policy])
        )
        write_eval_dir(
            root, model, policy, "grayscale", grid_outcomes(20, 1, gray[policy], DESIGN[policy])
        )
    (root / ".act-standard.tmp-99999").mkdir()  # an interrupted eval: skipped
    return root


@pytest.fixture(scope="module")
def smoke():
    """Smoke sizes with all seven scenarios (the smoke profile itself evaluates two)."""
    p = compose_params("smoke")
    return dataclasses.replace(
        p, eval=dataclasses.replace(p.eval, scenarios=EvalConfig().scenarios)
    )


@pytest.fixture(scope="module")
def tracking(tmp_path_factory) -> str:
    db = tmp_path_factory.mktemp("mlflow") / "mlflow.db"
    return f"sqlite:///{db}"


@pytest.fixture(scope="module")
def report(eval_dir, smoke, tracking, tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("rep") / "report"
    models = tmp_path_factory.mktemp("models")
    (models / "act.json").write_text(json.dumps({"policy": "act", "train_loss": 0.3, "steps": 9}))
    summary = build_report(eval_dir, out, smoke, models_dir=models, tracking_uri=tracking)
    return out, summary


# ---------------------------------------------------------------------- statistics
# ---------------------------------------------------------------------- tables
def test_success_table_equals_hand_computed(report):
    out, _ = report
    t = pd.read_csv(out / "success.csv")
    assert len(t) == 3 * 5 + 2 * 2
    r = t[(t.scenario == "standard") & (t.policy == "corract")].iloc[0]
    assert (r.episodes, r.success, r.relaxed) == (20, 18, 19)
    assert r.success_pct == pytest.approx(90.0)
    assert (r.success_lo_pct, r.success_hi_pct) == pytest.approx((69.90, 97.21), abs=0.01)
    assert r.paper_success_pct == 96.0
    dp = t[(t.scenario == "target_maneuver") & (t.policy == "dp")].iloc[0]
    assert (dp.success_pct, dp.relaxed_pct, dp.paper_relaxed_pct) == (0.0, 50.0, 23.0)
    assert math.isnan(dp.paper_success_pct)  # the paper gives DP's relaxed rate only
    mc = t[(t.scenario == "monte_carlo") & (t.policy == "corract")].iloc[0]
    assert (mc.episodes, mc.success) == (50, 48)
    assert list(t.scenario.unique()) == [*MAIN, "monte_carlo", "grayscale"]
    assert list(t.policy.unique()) == ["corract", "act", "dp"]
    md = (out / "success.md").read_text()
    assert "| standard | corract | 20 | 90.0 [69.9, 97.2] | 96.0 | 95.0 [76.4, 99.1] | - |" in md


def test_oscillation_table_equals_hand_computed(report):
    out, _ = report
    t = pd.read_csv(out / "oscillation.csv")
    r = t[(t.scenario == "low_light") & (t.policy == "act")].iloc[0]
    f = 1 + 0.01 * np.arange(N)  # jerk scales
    g = f * np.r_[np.ones(6), 5.0, 5.0, np.ones(12)]  # MASD: act's relaxed-only 6, 7 are 5x
    assert r.masd_mean == pytest.approx(0.08 * JOINT_WEIGHTS.mean() * g.mean())
    assert r.masd_j1 == pytest.approx(0.08 * 1.0 * g.mean())
    assert r.masd_j2 == pytest.approx(0.08 * 1.2 * g.mean())
    assert r.jerk_mean == pytest.approx(3.0 * JOINT_WEIGHTS.mean() * f.mean())
    per_episode = 0.08 * JOINT_WEIGHTS.mean() * g
    half = t95(N - 1) * per_episode.std(ddof=1) / math.sqrt(N)
    assert (r.masd_lo, r.masd_hi) == pytest.approx((r.masd_mean - half, r.masd_mean + half))
    assert (r.paper_masd, r.paper_jerk, r.control_hz) == (0.259, 10.42, 10.0)


def test_summary_and_plot_data(report):
    out, summary = report
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk == summary
    assert summary["results"]["corract"]["standard"]["success"] == pytest.approx(0.9)
    assert summary["results"]["dp"]["standard"]["relaxed_success"] == pytest.approx(0.5)
    assert summary["missing"] == "dp on monte_carlo, grayscale"
    assert "disagrees with MASD limits" not in (out / "REPORT.md").read_text()
    plots = pd.read_csv(out / "plots" / "success.csv")
    assert plots.label.iloc[0] == "standard/corract" and plots.strict_pct.iloc[0] == 90.0
    cells = pd.read_csv(out / "plots" / "grid_cells.csv")
    gray = cells[(cells.scenario == "grayscale") & (cells.policy == "act")]
    assert len(gray) == 20 and gray.success_rate.sum() == 3
    assert {"lateral_offset", "speed", "dq1", "dq2"} <= set(cells.columns)


# ---------------------------------------------------------------------- verdicts
def test_reproducing_design_reproduces_every_claim(report):
    out, summary = report
    assert summary["claims"] == {f"C{i}": REPRODUCES for i in range(1, 7)}, summary["claims"]
    text = (out / "REPORT.md").read_text()
    assert "**Verdict: reproduces.**" in text
    claims = json.loads((out / "claims.json").read_text())
    c1 = next(c for c in claims if c["claim"] == "C1")
    assert len(c1["parts"]) == 10 and all(p["status"] == REPRODUCES for p in c1["parts"])


def test_claims_follow_the_data(eval_dir):
    """The same folders with outcomes changed in memory: verdicts are computed, not written."""
    runs, _ = load_eval_dir(eval_dir)
    e = runs[("corract", "target_occlusion")].episodes
    e["success"] = np.arange(N) < 3  # corract 3/20 vs act 6/20: not yet a contradiction
    v = {x.claim: x for x in evaluate_claims(runs)}
    assert v["C1"].status == INCONCLUSIVE and "target_occlusion" in v["C1"].reason
    e["success"] = False  # 0/20 vs dp 0/20: tie, and vs act 6/20 -> contradicted
    runs[("act", "target_occlusion")].episodes["success"] = np.arange(N) < 12
    v = {x.claim: x for x in evaluate_claims(runs)}
    assert v["C1"].status == NOT_REPRODUCED
    assert v["C1"].reason.startswith("contradicted by 1 of 10: target_occlusion: corract > act")
    # DP without relaxed successes fails by aim
    for s in MAIN:
        runs[("dp", s)].episodes["relaxed_success"] = False
    assert {x.claim: x for x in evaluate_claims(runs)}["C6"].status == NOT_REPRODUCED
    # corract's MASD above ACT's in one scenario
    runs[("corract", "standard")].episodes[[f"masd_j{i}" for i in range(1, 7)]] *= 10.0
    c2 = {x.claim: x for x in evaluate_claims(runs)}["C2"]
    assert c2.status == NOT_REPRODUCED and "standard: MASD corract < act" in c2.reason


def test_competence_compares_standard_success_with_the_papers(report, eval_dir):
    """corract 18/20 and dp's relaxed 10/20 are within the paper's 96% and 51%; act's 6/20 lies
    below its 60%, and the report says a verdict involving it measures this training."""
    out, summary = report
    assert {k: v.split(":")[0] for k, v in summary["competence"].items()} == {
        "corract": "as the paper's",
        "act": "below the paper's",
        "dp": "as the paper's",
    }
    assert "relaxed 50.0%" in summary["competence"]["dp"]
    text = (out / "REPORT.md").read_text()
    assert "act: the 95% interval lies wholly below the paper's rate" in text
    runs, _ = load_eval_dir(eval_dir)
    runs[("corract", "standard")].episodes["success"] = np.arange(N) < 2  # 2/20 vs 96%
    parts = {p.label: p.status for p in competence(runs)}
    assert parts["corract"] == "below the paper's"


def test_missing_data_and_a_contradiction(tmp_path, model, smoke):
    """Two folders only: C1 is contradicted by the one scenario there; the rest not evaluated."""
    root = tmp_path / "eval"
    write_eval_dir(root, model, "corract", "standard", main_outcomes("corract", 4, 5, 0.1, 1, 0.01))
    write_eval_dir(root, model, "act", "standard", main_outcomes("act", 16, 16, 0.05, 1, 0.001))
    dp = main_outcomes("dp", 1, 1, 2.0, 30, 0.01)  # success despite MASD 2 rad/s^2 > 0.178
    write_eval_dir(root, model, "dp", "standard", dp)
    (root / "notes").mkdir()  # no episodes.parquet: skipped with a note
    out = tmp_path / "report"
    s = build_report(root, out, smoke, models_dir=tmp_path / "none")
    assert s["claims"]["C1"].startswith(NOT_REPRODUCED)
    assert s["claims"]["C2"].startswith(NOT_REPRODUCED)  # corract 2x ACT's MASD
    assert s["claims"]["C3"].startswith(NOT_REPRODUCED)  # 10x ACT's divergence
    for c in ("C4", "C5"):
        assert s["claims"][c].startswith(f"{NOT_EVALUATED} (missing: "), s["claims"][c]
    assert "corract on monte_carlo" in s["claims"]["C4"]
    # one DP relaxed success, not lost to MASD: 0/1 [0, 79%] includes 50%
    assert s["claims"]["C6"] == (
        "inconclusive (interval includes 50%: dp; missing: dp on low_light, camera_occlusion, "
        "target_occlusion, target_maneuver)"
    )
    text = (out / "REPORT.md").read_text()
    assert "but not found: " in text and "corract on low_light" in text
    assert "no episodes.parquet" in text
    assert "dp-standard: strict success of 1 of 20 episodes disagrees with MASD limits" in text
    assert "Not drawn: no policy ran grayscale." in text
    assert (out / "figures" / "radar.png").is_file() and (
        out / "figures" / "clusters.png"
    ).is_file()


def test_a_seeds_sweep_decides_c1_and_enters_the_report(tmp_path, model, smoke):
    """One run each says corract 4/20 < act 16/20; a seeds sweep of both says the opposite with
    its spread: C1's standard-vs-act part is then the sweep's (test_missing_data_... is the
    same folders without it)."""
    root = tmp_path / "eval"
    write_eval_dir(root, model, "corract", "standard", main_outcomes("corract", 4, 5, 0.1, 1, 0.01))
    write_eval_dir(root, model, "act", "standard", main_outcomes("act", 16, 16, 0.05, 1, 0.001))
    sweeps = tmp_path / "sweeps"
    sweeps.mkdir()
    points = [
        {
            "status": "ran",
            "overrides": {"train.seed": seed},
            "metrics": {
                f"results/eval/{p}-standard/metrics.json": {
                    "policy": p,
                    "scenario": "standard",
                    "success_rate": r,
                    "episodes": 20,
                }
                for p, r in (("corract", ours), ("act", theirs))
            },
        }
        for seed, ours, theirs in ((None, 0.85, 0.3), (1, 0.9, 0.35), (2, 0.8, 0.25))
    ]
    body = {"sweep_id": "seeds-t", "profile": "smoke", "swept": ["train.seed"], "points": points}
    (sweeps / "seeds-t.json").write_text(json.dumps(body))
    out = tmp_path / "report"
    s = build_report(root, out, smoke, models_dir=tmp_path / "none", sweeps_dir=sweeps)
    c1 = next(c for c in json.loads((out / "claims.json").read_text()) if c["claim"] == "C1")
    (part,) = c1["parts"]
    assert part["label"] == "standard: corract > act (across seeds)"
    assert part["status"] == REPRODUCES, part
    assert s["across_seeds"]["act/standard"]["seeds"] == 3
    text = (out / "REPORT.md").read_text()
    assert "## Across training seeds" in text and "null: 85% (20)" in text
    # the manifest has no per-seed MASD or jerk: C2 stays with the pipeline's runs
    c2 = next(c for c in json.loads((out / "claims.json").read_text()) if c["claim"] == "C2")
    assert c2["parts"] and not any("across seeds" in p["label"] for p in c2["parts"])


# ---------------------------------------------------------------------- figures, MLflow
def test_figures_are_written_and_logged(report, tracking):
    import mlflow

    out, _ = report
    figs = sorted(p.name for p in (out / "figures").iterdir())
    for name in ("radar", "monte_carlo_map", "grayscale_map", "torque_closure"):
        assert f"{name}.png" in figs and f"{name}.svg" in figs
    for name in ("clusters", "reaction_torque", "learning_curves"):
        assert f"{name}.png" in figs
    assert (out / "plots" / "divergence_corract.csv").is_file()
    client = mlflow.MlflowClient(tracking_uri=tracking)
    run = client.search_runs(
        [client.get_experiment_by_name("corract").experiment_id], "tags.kind = 'report'"
    )[0]
    assert run.data.metrics["success/corract/standard"] == pytest.approx(0.9)
    logged = {a.path for a in client.list_artifacts(run.info.run_id, "figures")}
    assert "figures/radar.png" in logged and "figures/clusters.png" in logged


# ---------------------------------------------------------------------- bad inputs
def test_bad_parquet_fails_clearly_and_writes_nothing(
    eval_dir, tmp_path, smoke, monkeypatch, capsys
):
    import shutil
    import sys

    from pipeline.cli import main

    root = tmp_path / "eval"
    shutil.copytree(eval_dir / "act-standard", root / "act-standard")
    shutil.copytree(eval_dir / "corract-standard", root / "corract-standard")
    bad = root / "corract-standard" / "episodes.parquet"
    pd.read_parquet(bad).drop(columns=["masd_j2"]).to_parquet(bad)
    out = tmp_path / "report"
    out.mkdir()
    (out / "REPORT.md").write_text("the previous report\n")
    with pytest.raises(ReportInputError, match=r"corract-standard/episodes.parquet.*'masd_j2'"):
        build_report(root, out, smoke)
    argv = ["corract", "report", "--eval-dir", str(root), "--out", str(out), "--no-mlflow"]
    monkeypatch.setattr(sys, "argv", [*argv, "--profile", "smoke"])
    with pytest.raises(SystemExit) as exit_:
        main()
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "episodes.parquet: missing required column(s) ['masd_j2']" in err
    assert "Traceback" not in err
    assert (out / "REPORT.md").read_text() == "the previous report\n"  # untouched
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temporaries


def test_other_bad_inputs_are_named(eval_dir, tmp_path, smoke):
    import shutil

    root = tmp_path / "eval"
    shutil.copytree(eval_dir / "act-standard", root / "act-standard")
    path = root / "act-standard" / "episodes.parquet"
    df = pd.read_parquet(path)
    df.assign(success="yes").to_parquet(path)
    with pytest.raises(ReportInputError, match="column 'success': expected booleans"):
        load_eval_dir(root)
    df.to_parquet(path)
    shutil.copytree(root / "act-standard", root / "act-standard-again")
    with pytest.raises(ReportInputError, match="as does"):
        load_eval_dir(root)
    shutil.rmtree(root / "act-standard-again")
    trace = next((root / "act-standard" / "traces").iterdir())
    trace.write_bytes(b"not a zip")
    with pytest.raises(ReportInputError, match=f"{trace.name}: cannot read trace"):
        build_report(root, tmp_path / "report", smoke)
    assert not (tmp_path / "report").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    with pytest.raises(FileNotFoundError):
        load_eval_dir(tmp_path / "nowhere")


# ---------------------------------------------------------------------- compare
def test_compare_tables_mlflow_runs(tracking, tmp_path):
    """On the module's store (one SQLite schema migration per module: several seconds here);
    the report run logged there is not an eval run."""
    import mlflow

    from corract.report.compare import compare_runs, format_table
    from pipeline.tracking import ensure_experiment

    uri = tracking
    ensure_experiment(uri)
    mlflow.set_tracking_uri(uri)
    mlflow.set_experiment("corract")
    for policy, scenario, rate in (
        ("act", "standard", 0.2),
        ("corract", "standard", 0.5),
        ("corract", "standard", 0.9),  # newer: shown
        ("corract", "low_light", 0.7),
    ):
        with mlflow.start_run(run_name=f"eval-{policy}-{scenario}-smoke"):
            mlflow.set_tags({"kind": "eval", "policy": policy, "scenario": scenario})
            mlflow.log_metrics({"success_rate": rate, "mean_masd_all_joints": rate / 10})
    with mlflow.start_run(run_name="train-act-smoke-s0"):
        mlflow.log_params({"policy_name": "act"})
        mlflow.log_metric("final/val_loss", 0.5)
    t = compare_runs(uri, metrics=["success_rate", "metrics.mean_masd_all_joints"])
    cols = ["policy", "scenario", "runs", "run", "success_rate", "mean_masd_all_joints"]
    assert list(t.columns) == cols
    assert t.iloc[0].tolist() == ["act", "standard", 1, "eval-act-standard-smoke", 0.2, 0.02]
    assert t[["policy", "scenario"]].values.tolist()[1:] == [
        ["corract", "low_light"],
        ["corract", "standard"],
    ]
    row = t[(t.policy == "corract") & (t.scenario == "standard")].iloc[0]
    assert (row.runs, row.success_rate) == (2, 0.9)
    assert len(compare_runs(uri, metrics=["success_rate"], latest=False)) == 4
    train = compare_runs(uri, kind="train", metrics=["final/val_loss"])
    assert train.to_dict("records") == [
        {"policy": "act", "runs": 1, "run": "train-act-smoke-s0", "final/val_loss": 0.5}
    ]
    assert "corract" in format_table(t)
    with pytest.raises(ValueError, match="no metric"):
        compare_runs(uri, metrics=["nope"])
    with pytest.raises(ValueError, match="no tag or param 'nope'"):
        compare_runs(uri, metrics=["success_rate"], by=["nope"])
    with pytest.raises(FileNotFoundError):
        compare_runs(f"sqlite:///{tmp_path / 'absent.db'}")


def test_an_episode_row_times_the_grasp_and_the_rest_after_it(model):
    """Grasped from step 21 (2.1 s), at rest for the last 5 of 30 steps: rest after 0.5 s."""
    spec = EvalSpec("act", None, "standard", (None,), (0,), SimConfig(), 1, 0.0)
    rng = np.random.default_rng(0)
    row, _ = episode_row(spec, _trace(rng, 0.0, True, True, [0.01] * 6, [1.0] * 6), model, None, 0)
    assert row["stopped"] and row["time_to_grasp"] == pytest.approx(2.1)
    assert row["time_to_rest"] == pytest.approx(0.5)
    row, _ = episode_row(
        spec, _trace(rng, 0.0, False, False, [0.01] * 6, [1.0] * 6), model, None, 0
    )
    assert not row["stopped"] and math.isnan(row["time_to_rest"])
    assert summarize([row])["mean_time_to_rest"] is None  # no episode came to rest
