"""The sweep flow (pipeline/flows.py) end to end on a tiny DVC project, under Prefect's test
harness: the smoke grid's two points become DVC experiments with their metrics and MLflow runs
tagged with the sweep's id; a rerun skips both; a bad grid fails before anything runs; a Dask
LocalCluster on 127.0.0.1 gives the local runner's metrics; evaluation episodes fan out as tasks.

The tiny project has this repository's params (conf/ with Hydra when this repository composes
params.yaml that way, else params.yaml), so the grid is validated as for the real pipeline, and
one cheap stage (toy.py) standing in for the pipeline: it reads params.yaml, writes metrics.json
and logs an MLflow run with `pipeline.tracking.sweep_tags()`.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from corract.runner import RunnerSpec
from corract.schema import ConfigError
from corract.sweep import dvc_params, load_grid
from corract.sweep_summary import sweep_summary
from tests.sweep_project import REPO, TOY, make_project, mlflow_runs, run

SMOKE = REPO / "sweeps" / "smoke.yaml"


def _reattach_stream_handlers() -> None:
    """Point every logging StreamHandler at the real stderr.

    A handler created while pytest captured output (Prefect configures its loggers when first
    imported, which any earlier test importing `pipeline.cli` does) keeps that capture's stream,
    which pytest closes after the test: Prefect's flow logs would then fail with "I/O operation on
    closed file" (and recurse) in this module when the whole suite runs.
    """
    import logging

    loggers = [logging.getLogger(), *logging.root.manager.loggerDict.values()]
    for logger in loggers:
        for h in getattr(logger, "handlers", []):
            ours = type(h).__module__.startswith("_pytest")  # pytest's own capture handlers
            plain = isinstance(h, logging.StreamHandler) and not isinstance(h, logging.FileHandler)
            if plain and not ours and h.stream not in (sys.__stderr__, sys.__stdout__):
                with h.lock:  # not setStream: it flushes the old, possibly closed, stream
                    h.stream = sys.__stderr__


@pytest.fixture(autouse=True)
def _real_streams():
    _reattach_stream_handlers()
    yield


@pytest.fixture(scope="module", autouse=True)
def harness(tmp_path_factory: pytest.TempPathFactory):
    """One Prefect test server for the module (starting one takes seconds)."""
    import logging

    _reattach_stream_handlers()
    mp = pytest.MonkeyPatch()
    # a log line that still meets a closed capture stream is dropped, not raised into the flow
    mp.setattr(logging, "raiseExceptions", False)
    mp.setenv("PREFECT_HOME", str(tmp_path_factory.mktemp("prefect_home")))
    mp.setenv("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
    mp.setenv("DO_NOT_TRACK", "true")
    mp.delenv("MLFLOW_TRACKING_URI", raising=False)
    mp.delenv("OMP_NUM_THREADS", raising=False)  # the sweep sets it per point (point_threads)
    mp.delenv("PREFECT_API_URL", raising=False)
    # the toy stage imports pipeline.tracking from this checkout
    mp.setenv(
        "PYTHONPATH", os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))
    )
    from prefect.testing.utilities import prefect_test_harness

    with prefect_test_harness(server_startup_timeout=120):
        _reattach_stream_handlers()  # the harness configures Prefect's logging again
        yield
    mp.undo()


def _scores(result: dict) -> dict[str, float]:
    return {p["exp_name"]: p["metrics"]["metrics.json"]["score"] for p in result["points"]}


@pytest.fixture(scope="module")
def local(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    from pipeline.flows import run_sweep

    project = make_project(tmp_path_factory.mktemp("local") / "project")
    _reattach_stream_handlers()  # module fixtures run before the function-scoped one
    return project, run_sweep(SMOKE, project, RunnerSpec("threads", workers=2))


def test_smoke_grid_runs_end_to_end(local: tuple[Path, dict]) -> None:
    from pipeline.flows import exp_ref, manifest_path, sweep_runs

    project, result = local
    s = load_grid(SMOKE, project)
    assert result["sweep_id"] == s.sweep_id
    assert [p["status"] for p in result["points"]] == ["ran", "ran"]
    for p in s.points:
        assert exp_ref(project, p.exp_name) is not None  # a DVC experiment per point
    # metrics as the stage computed them from each point's params (smoke profile, seeds 0, 1)
    for p in s.points:
        params = dvc_params(project, p.set_args(s.profile)[1::2])
        assert params["profile"] == "smoke" and params["seed"] == p.overrides["seed"]
        expected = (
            params["seed"] * 10 + params["data"]["pair_gap"] + params["data"]["chunk_size"] / 100
        )
        assert _scores(result)[p.exp_name] == pytest.approx(expected)
    # two points at a time share this machine's cores: each stage ran with its share of threads
    threads = RunnerSpec("threads", workers=2).point_threads()
    assert {p["metrics"]["metrics.json"]["omp_threads"] for p in result["points"]} == {threads}
    assert manifest_path(project, s.sweep_id).is_file()
    # MLflow: the stage's runs carry the sweep's tags (from the environment); one sweep-point run
    # per point with the overrides as params
    runs = mlflow_runs(project, s.sweep_id)
    toy = runs[runs["tags.kind"] == "toy"]
    assert sorted(toy["tags.corract.sweep.seed"]) == ["0", "1"]
    assert set(toy["tags.corract.sweep_point"]) == {p.key for p in s.points}
    points = runs[runs["tags.kind"] == "sweep-point"]
    assert sorted(points["params.seed"]) == ["0", "1"]
    assert sorted(points["metrics.metrics/score"]) == sorted(_scores(result).values())
    # the summary across the two seeds
    out = sweep_summary(sweep_runs(project, s.sweep_id))
    score = out[out.metric == "score"].iloc[0]
    assert (score.policy, score.scenario, score.n) == ("toy", "flat", 2)
    assert score["mean"] == pytest.approx(sum(_scores(result).values()) / 2)
    from_mlflow = sweep_summary(sweep_runs(project, s.sweep_id, source="mlflow"))
    assert from_mlflow[from_mlflow.metric == "score"].iloc[0]["mean"] == pytest.approx(
        score["mean"]
    )


def test_rerun_skips_points_already_run(local: tuple[Path, dict]) -> None:
    from pipeline.flows import run_sweep

    project, first = local
    again = run_sweep(SMOKE, project)
    assert [p["status"] for p in again["points"]] == ["skipped", "skipped"]
    assert _scores(again) == _scores(first)
    runs = mlflow_runs(project, first["sweep_id"])
    assert (runs["tags.kind"] == "toy").sum() == 2  # no stage ran again
    assert (runs["tags.kind"] == "sweep-point").sum() == 2  # no second sweep-point run


def test_a_manifests_points_are_kept_across_commits_and_clones(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A sweep longer than one sitting: its manifest, committed, carries the finished points to a
    new commit and a fresh clone (no experiments, no DVC cache, no MLflow store there) without
    running them; a change to what they are made of (a stage's code) runs them again."""
    from pipeline.flows import manifest_path, run_sweep

    # each project tracks into its own store (mlflow.set_tracking_uri, as _mlflow_runs calls
    # it, exports MLFLOW_TRACKING_URI, which project_tracking_uri would follow)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    project = make_project(tmp_path / "project")
    first = run_sweep(SMOKE, project)
    assert [p["status"] for p in first["points"]] == ["ran", "ran"]
    manifest = manifest_path(project, first["sweep_id"]).relative_to(project)
    run(["git", "add", "-f", str(manifest)], project)
    run(["git", "commit", "-qm", "the sweep's results"], project)  # a new baseline
    clone = tmp_path / "clone"
    run(["git", "clone", "-q", str(project), str(clone)], tmp_path)
    for key, value in (("user.email", "test@example.com"), ("user.name", "test")):
        run(["git", "config", key, value], clone)
    again = run_sweep(SMOKE, clone)
    assert [p["status"] for p in again["points"]] == ["kept", "kept"]
    assert _scores(again) == _scores(first)
    runs = mlflow_runs(clone, first["sweep_id"])
    assert not (runs["tags.kind"] == "toy").any()  # no stage ran in the clone
    assert (runs["tags.kind"] == "sweep-point").sum() == 2  # its own store has the points
    (clone / "toy.py").write_text(TOY.replace("/ 100", "/ 1000"))
    run(["git", "commit", "-qam", "the stage changed"], clone)
    changed = run_sweep(SMOKE, clone)
    assert [p["status"] for p in changed["points"]] == ["ran", "ran"]
    assert _scores(changed) != _scores(first)


def test_a_point_at_the_pipelines_own_params_is_restored_not_rerun(tmp_path: Path) -> None:
    """sweeps/seeds.yaml's first point (train.seed null, the profile's value): after a `dvc repro`
    of the workspace its stages are unchanged, so the point is the pipeline's own study, restored
    in seconds; the point that changes train.seed runs its stage."""
    import json

    import yaml

    from pipeline.flows import run_sweep

    project = make_project(tmp_path / "project", stage_params="[seed, data, train]")
    run([sys.executable, "-m", "dvc", "repro", "-q"], project)  # the pipeline's own study
    run(["git", "add", "-A"], project)
    run(["git", "commit", "-qm", "repro"], project)
    profile = yaml.safe_load((project / "params.yaml").read_text())["profile"]
    grid = tmp_path / "seeds.yaml"
    grid.write_text(f"name: base\nprofile: {profile}\ngrid:\n  train.seed: [null, 1]\n")
    result = run_sweep(grid, project)
    assert [p["status"] for p in result["points"]] == ["ran", "ran"]
    toy = mlflow_runs(project, result["sweep_id"])
    toy = toy[toy["tags.kind"] == "toy"]
    assert list(toy["tags.corract.sweep.train.seed"]) == ["1"]  # only the new seed's stage ran
    workspace = json.loads((project / "metrics.json").read_text())["score"]
    assert list(_scores(result).values()) == [workspace, workspace]  # train.seed is not in score
    # the stage downstream of the restored one found its input
    judged = [p["metrics"]["judge.json"]["judged"] for p in result["points"]]
    assert judged == [workspace, workspace]
    # a point that changes only what the downstream stage reads: that stage runs on the restored
    # stage's cached output (as an `inference.*` sweep evaluates the pipeline's own policies)
    grid.write_text(f"name: agg\nprofile: {profile}\ngrid:\n  inference.agg_k: [0.02]\n")
    agg = run_sweep(grid, project)
    assert [p["metrics"]["judge.json"]["judged"] for p in agg["points"]] == [workspace]
    assert not (mlflow_runs(project, agg["sweep_id"])["tags.kind"] == "toy").any()


def test_a_fresh_clone_reruns_the_stages_no_cache_holds(tmp_path: Path) -> None:
    """In a clone (git's files, no DVC cache) the point at the pipeline's own params cannot be
    restored: the stage whose output no cache holds runs again and the stage downstream reads
    its output. (With `dvc exp run --allow-missing` the first stage was skipped as unchanged and
    the next failed on the missing file.)"""
    import yaml

    from pipeline.flows import run_sweep

    project = make_project(tmp_path / "project", stage_params="[seed, data, train]")
    run([sys.executable, "-m", "dvc", "repro", "-q"], project)
    run(["git", "add", "-A"], project)
    run(["git", "commit", "-qm", "repro"], project)
    clone = tmp_path / "clone"
    run(["git", "clone", "-q", str(project), str(clone)], tmp_path)
    for key, value in (("user.email", "test@example.com"), ("user.name", "test")):
        run(["git", "config", key, value], clone)
    assert not (clone / "toy.model").exists() and not (clone / ".dvc" / "cache").exists()
    profile = yaml.safe_load((clone / "params.yaml").read_text())["profile"]
    grid = tmp_path / "base.yaml"
    grid.write_text(f"name: base\nprofile: {profile}\ngrid:\n  train.seed: [null]\n")
    result = run_sweep(grid, clone)
    assert [p["status"] for p in result["points"]] == ["ran"]
    toy = mlflow_runs(clone, result["sweep_id"])
    assert (toy["tags.kind"] == "toy").sum() == 1  # the first stage ran in the point
    (point,) = result["points"]
    assert point["metrics"]["judge.json"]["judged"] == point["metrics"]["metrics.json"]["score"]


def test_a_commit_made_while_a_sweep_runs_keeps_its_points_metrics(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A point's metrics are read from the experiments of the sweep's baseline commit, not
    HEAD's: a commit made while the sweep runs (a README edit) must not leave the manifest's
    points without metrics."""
    import pipeline.flows as flows

    project = make_project(tmp_path / "project")
    real = flows.run_point

    def run_then_commit(point, *args, **kwargs):
        out = real(point, *args, **kwargs)
        (project / f"notes-{point.index}.md").write_text("written while the sweep ran\n")
        run(["git", "add", f"notes-{point.index}.md"], project)
        run(["git", "commit", "-qm", f"a commit during point {point.index}"], project)
        return out

    monkeypatch.setattr(flows, "run_point", run_then_commit)
    result = flows.run_sweep(SMOKE, project, RunnerSpec("threads", workers=1))
    assert [p["status"] for p in result["points"]] == ["ran", "ran"]
    for p in result["points"]:
        assert p["metrics"]["metrics.json"]["seed"] == p["overrides"]["seed"]


def test_a_training_another_point_ran_is_restored_from_the_run_cache(tmp_path: Path) -> None:
    """A point whose first stage (as train) has the params of a point that ran before, in
    another sweep, restores it from DVC's run cache and runs only what differs downstream (as
    evaluating sweeps/seeds.yaml's trained seeds on more scenarios): it needs the train stages to
    have no `persist` output, which turns the run cache off."""
    from pipeline.flows import run_sweep

    project = make_project(tmp_path / "project")
    first = run_sweep(SMOKE, project)  # seeds 0 and 1: the toy stage ran twice
    grid = tmp_path / "judge.yaml"
    grid.write_text(
        "name: judge\nprofile: smoke\nfixed: {inference.agg_k: 0.02}\ngrid:\n  seed: [1]\n"
    )
    again = run_sweep(grid, project)
    assert [p["status"] for p in again["points"]] == ["ran"]
    assert not (mlflow_runs(project, again["sweep_id"])["tags.kind"] == "toy").any()
    seed1 = next(p for p in first["points"] if p["overrides"]["seed"] == 1)
    assert _scores(again) == {again["points"][0]["exp_name"]: _scores(first)[seed1["exp_name"]]}
    assert (
        again["points"][0]["metrics"]["judge.json"]["judged"] == _scores(first)[seed1["exp_name"]]
    )


def test_the_manifest_keeps_each_point_as_it_ends(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The manifest is rewritten as each point ends: a sweep stopped while a point still runs
    (the end of a sitting) has recorded the points that ended, with their fingerprints."""
    import json
    import time

    import pipeline.flows as flows

    project = make_project(tmp_path / "project")
    s = load_grid(SMOKE, project)
    manifest = flows.manifest_path(project, s.sweep_id)
    seen: list[list[dict]] = []

    def fake_run_point(point, *args, **kwargs):
        out = {"index": point.index, "key": point.key, "exp_name": point.exp_name,
               "status": "ran", "rev": None, "seconds": 0.0}  # fmt: skip
        if point.index == 1:  # still running: wait for the first point's record
            for _ in range(300):
                if manifest.is_file():
                    seen.append(json.loads(manifest.read_text())["points"])
                    break
                time.sleep(0.1)
            raise RuntimeError("stopped")
        return out

    monkeypatch.setattr(flows, "run_point", fake_run_point)
    with pytest.raises(RuntimeError, match="1 of 2 point"):
        flows.run_sweep(SMOKE, project, RunnerSpec("threads", workers=2))
    assert [[p["index"] for p in points] for points in seen] == [[0]]  # before point 1 ended
    assert seen[0][0]["status"] == "ran" and seen[0][0]["fingerprint"]
    final = json.loads(manifest.read_text())["points"]
    assert [(p["index"], p["status"]) for p in final] == [(0, "ran"), (1, "failed")]
    assert final[1]["fingerprint"] is None  # a failed point runs again


def test_cli_lists_and_summarises(local: tuple[Path, dict], monkeypatch: pytest.MonkeyPatch):
    from typer.testing import CliRunner

    from pipeline.cli import app

    project, result = local
    monkeypatch.chdir(project)
    listing = CliRunner().invoke(app, ["sweep", str(SMOKE), "--dry-run"])
    assert listing.exit_code == 0, listing.output
    assert f"sweep {result['sweep_id']}" in listing.output
    assert listing.output.count(" done ") == 2
    table = CliRunner().invoke(app, ["sweep", "summary", result["sweep_id"], "--metric", "score"])
    assert table.exit_code == 0, table.output
    assert "toy" in table.output and "flat" in table.output and "ci95_low" in table.output
    # `corract compare --sweep ID` gives the same spread across seeds
    compared = CliRunner().invoke(app, ["compare", "--sweep", result["sweep_id"]])
    assert compared.exit_code == 0, compared.output
    assert "toy" in compared.output and "ci95_low" in compared.output


def test_bad_grid_fails_before_anything_runs(tmp_path: Path, local: tuple[Path, dict]) -> None:
    from pipeline.flows import run_sweep

    project, _ = local
    before = subprocess.run(
        ["git", "for-each-ref", "refs/exps"], cwd=project, capture_output=True, text=True
    ).stdout
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nprofile: smoke\ngrid:\n  seed: [0, 1]\n  data.pair_gap: [1, 'x']\n")
    with pytest.raises(ConfigError, match=r"grid.data.pair_gap\[1\]: expected an integer"):
        run_sweep(bad, project)
    after = subprocess.run(
        ["git", "for-each-ref", "refs/exps"], cwd=project, capture_output=True, text=True
    ).stdout
    assert after == before
    assert not list((project / "results" / "sweeps").glob("bad-*"))


def test_dask_local_cluster_gives_the_local_metrics(
    tmp_path: Path, local: tuple[Path, dict]
) -> None:
    pytest.importorskip("prefect_dask")
    from distributed import LocalCluster

    from pipeline.flows import run_sweep

    project = make_project(tmp_path / "project")
    with LocalCluster(
        n_workers=1,
        threads_per_worker=2,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        result = run_sweep(SMOKE, project, RunnerSpec("dask", address=cluster.scheduler_address))
    assert [p["status"] for p in result["points"]] == ["ran", "ran"]
    assert all(not p["worker"].endswith(f":{os.getpid()}") for p in result["points"])  # remote
    assert _scores(result) == _scores(local[1])


def test_evaluation_episodes_fan_out_as_tasks(monkeypatch: pytest.MonkeyPatch) -> None:
    """Shards of one cell each, run as tasks, give what one evaluate() call gives."""
    import dataclasses

    from corract import evaluate as ev
    from pipeline.evaluate_flow import episode_shards, evaluate_with_prefect

    def fake(spec, workers=1, progress=None):
        return [
            {"index": i, "row": {"cell": c, "seed": s}, "trace": i < spec.keep_traces,
             "frames": i < spec.record}
            for i, c, s in spec.episodes()
        ]  # fmt: skip

    spec = ev.EvalSpec("expert", None, "grid", (0, 1), (10, 11, 12), None, 1, 0.0,
                       keep_traces=4, record=1)  # fmt: skip
    shards = episode_shards(spec, 2)
    assert [(o, s.cells, s.seeds) for o, s in shards] == [
        (0, (0,), (10, 11)), (2, (0,), (12,)), (3, (1,), (10, 11)), (5, (1,), (12,)),
    ]  # fmt: skip
    monkeypatch.setattr(ev, "evaluate", fake)
    got = evaluate_with_prefect(spec, RunnerSpec("threads", workers=1), shard_size=2)
    assert got == fake(spec)
    with pytest.raises(ConfigError, match="process isolation"):
        evaluate_with_prefect(dataclasses.replace(spec), RunnerSpec("threads", workers=2))


def test_corract_eval_on_a_dask_cluster_gives_the_local_rows(tmp_path: Path) -> None:
    """`corract eval --runner dask`: the episodes run as Prefect tasks on a Dask LocalCluster
    (127.0.0.1) and give the very rows of the local worker pool."""
    pytest.importorskip("prefect_dask")
    import pandas as pd
    from typer.testing import CliRunner

    from pipeline.cli import app

    common = ["eval", "--policy", "expert", "--episodes", "2", "--seed", "3", "--workers"]
    common_tail = ["--profile", "smoke", "--no-track"]
    runs = {"local": ["1"], "dask": ["2", "--runner", "dask"]}
    rows = {}
    for name, how in runs.items():
        out = tmp_path / name
        res = CliRunner().invoke(app, [*common, *how, "--out", str(out), *common_tail])
        assert res.exit_code == 0, res.output
        rows[name] = pd.read_parquet(out / "episodes.parquet").drop(columns="wall_seconds")
        assert sorted(p.name for p in (out / "traces").iterdir()) == ["seed3.npz", "seed4.npz"]
    pd.testing.assert_frame_equal(rows["local"], rows["dask"])


def test_flows_never_import_torch_or_lightning() -> None:
    code = (
        "import sys, pipeline.flows, pipeline.commands.sweep; "
        "sys.exit(sorted({'torch', 'lightning'} & set(sys.modules)) or 0)"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO)
