"""`make repro` of the whole pipeline at the smoke profile, in a temporary copy of the repository.

Every stage of dvc.yaml (record, ingest, pairs, train x3, bench, limits, evaluate over every
policy x scenario, report) runs on the copy's code (bench/smoke_repro.py does the copying and
times the stages; the time is a benchmark, not asserted here). The checks are what a DVC user
relies on: every stage ran once, each evaluation holds the profile's episode count, the report
has a row per scenario, `dvc metrics show` finds the metrics, and a second `dvc repro` runs
nothing. The repository itself is left as it was.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from bench.smoke_repro import repository_state, run, smoke_pipeline
from pipeline.commands.eval import spread_cells

pytestmark = pytest.mark.pipeline  # not in the default run: `make test-pipeline`

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory) -> dict:
    before = repository_state()
    res = smoke_pipeline(tmp_path_factory.mktemp("smoke_repro"))
    res["params"] = yaml.safe_load((res["copy"] / "params.yaml").read_text())
    yield res
    assert repository_state() == before  # nothing in the repository was modified or written


def test_every_stage_runs_once(pipeline) -> None:
    copy, env = pipeline["copy"], pipeline["env"]
    stages = set(run(["dvc", "stage", "list", "--name-only"], copy, env).split())
    assert set(pipeline["first"]["stages"]) == stages
    p = pipeline["params"]
    evaluate = {f"evaluate@{a}-{s}" for a in p["eval"]["policies"] for s in p["eval"]["scenarios"]}
    assert evaluate <= stages


def test_evaluations_hold_the_profiles_episodes(pipeline) -> None:
    import sim

    p, copy = pipeline["params"], pipeline["copy"]
    for policy in p["eval"]["policies"]:
        for scenario in p["eval"]["scenarios"]:
            metrics = json.loads(
                (copy / "results" / "eval" / f"{policy}-{scenario}" / "metrics.json").read_text()
            )
            n = len(sim.SCENARIOS[scenario]().cells())
            cells = len(spread_cells(n, p["eval"]["max_cells"]))
            want = cells * p["eval"]["grid_episodes"] if n else p["eval"]["episodes"]
            assert metrics["episodes"] == want, (policy, scenario)


def test_report_has_a_row_per_scenario_and_dvc_finds_the_metrics(pipeline) -> None:
    p, copy, env = pipeline["params"], pipeline["copy"], pipeline["env"]
    report = copy / "results" / "report"
    success = (report / "success.csv").read_text()
    for scenario in p["eval"]["scenarios"]:
        assert scenario in success
    assert (report / "REPORT.md").stat().st_size > 0
    shown = json.loads(run(["dvc", "metrics", "show", "--json"], copy, env))
    files = {f for ws in shown.values() for f in (ws.get("data") or {})}
    assert "results/report/summary.json" in files
    assert "models/corract.json" in files
    assert "results/eval/corract-standard/metrics.json" in files


def test_a_second_repro_runs_nothing(pipeline) -> None:
    assert pipeline["second"]["stages"] == {}
    status = run(["dvc", "status"], pipeline["copy"], pipeline["env"])
    assert "up to date" in status
