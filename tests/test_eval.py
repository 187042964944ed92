"""Closed-loop evaluation: the latency model, the frame history, workers, errors, the CLI."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from typer.testing import CliRunner

from corract.compose import compose_params, write_params
from corract.data.pairs import pair_indices
from corract.policies import make_policy
from corract.policies.io import save_policy
from corract.policies.summary import features_from_params
from corract.rollout import Executor, PolicySource, latency_steps, run_episode
from pipeline.cli import app
from pipeline.commands.eval import spread_cells

runner = CliRunner()


@pytest.fixture(scope="module")
def smoke():
    return compose_params("smoke")


@pytest.fixture(scope="module")
def act_file(tmp_path_factory, smoke) -> Path:
    """A smoke-size ACT with random weights (the loop does not care how good it is)."""
    torch.manual_seed(0)
    policy = make_policy("act", smoke.policy_config("act"), features_from_params(smoke, 7), None)
    return save_policy(policy, tmp_path_factory.mktemp("models") / "act.ckpt")


def test_latency_steps_rule():
    assert latency_steps(0.0, 0.1) == 0
    assert latency_steps(35.0, 0.1) == 0  # fits within one period: ACT's own evaluation
    assert latency_steps(100.0, 0.1) == 0
    assert latency_steps(101.0, 0.1) == 2
    assert latency_steps(250.0, 0.1) == 3
    assert latency_steps(1200.0, 0.1) == 12
    with pytest.raises(ValueError):
        latency_steps(float("nan"), 0.1)


def _coded_chunk(t: int, k: int = 10) -> np.ndarray:
    """A chunk predicted at step t whose entry i is 100 t + i in every dimension: (k, 7)."""
    return (100.0 * t + np.arange(k, dtype=np.float32))[:, None] * np.ones((1, 7), np.float32)


@pytest.mark.parametrize("aggregate", [True, False])
def test_a_late_chunk_drops_its_stale_actions(aggregate):
    ex = Executor(latency=3, aggregate=aggregate, n_action_steps=5, agg_k=0.0)
    hold = np.full(7, -1.0, np.float32)
    ex.reset(hold)
    executed, queried = [], []
    for s in range(10):
        if ex.wants_query(s):
            queried.append(s)
            ex.add(s, _coded_chunk(s))
        executed.append(float(ex.action(s)[0]))
    assert executed[:3] == [-1.0, -1.0, -1.0]  # the arm holds until the first chunk arrives
    # the first chunk (from step 0) is applied at step 3 with ITS action for step 3
    assert executed[3] == 3.0
    if aggregate:  # one inference at a time: queries at 0, 3, 6, 9
        assert queried == [0, 3, 6, 9]
        # step 6: chunks from 0 (entry 6) and 3 (entry 3), equal weights with k = 0
        assert executed[6] == pytest.approx((6.0 + 303.0) / 2)
    else:  # queue of 5: the next query once the policy is free (max(L, m - L) = 3 steps on)
        assert queried == [0, 3, 6, 9]
        assert executed[4] == 4.0  # steps 3, 4 of chunk 0 ...
        assert executed[5] == 4.0  # ... then its last action while chunk 3 is still late
        assert executed[6:8] == [303.0, 304.0]  # chunk 3's actions for steps 6, 7
        assert executed[9] == 603.0


@pytest.mark.parametrize(
    ("n", "at_most", "cells"),
    [
        (25, 2, (0, 24)),
        (20, 3, (0, 10, 19)),
        (5, None, (0, 1, 2, 3, 4)),
        (3, 9, (0, 1, 2)),
        (25, 1, (0,)),
    ],
)
def test_max_cells_spreads_over_the_grid(n, at_most, cells):
    assert spread_cells(n, at_most) == cells


def test_a_grid_evaluates_max_cells_of_its_cells(tmp_path):
    params = write_params(
        tmp_path / "p.yaml", "smoke", ["eval.max_cells=2", "sim.episode_seconds=1.0"]
    )
    res = runner.invoke(
        app,
        [
            "eval",
            "--policy",
            "expert",
            "--scenario",
            "grayscale",
            "--workers",
            "1",
            "--out",
            str(tmp_path / "ev"),
            "--params",
            params.source,
            "--no-track",
        ],
    )
    assert res.exit_code == 0, res.output
    rows = pd.read_parquet(tmp_path / "ev" / "episodes.parquet")
    assert list(rows["cell"]) == [0, 19]


def test_without_latency_the_queue_equals_select_action(smoke, act_file):
    """L = 0, no aggregation: the executor runs n_action_steps of each chunk as the policy's own
    select_action queue does."""
    from corract.policies.io import load_policy

    policy = load_policy(act_file)
    chunks = [_coded_chunk(t, policy.features.chunk_size) for t in range(12)]
    ex = Executor(latency=0, aggregate=False, n_action_steps=4)
    ex.reset(np.zeros(7, np.float32))
    got = []
    for s in range(12):
        if ex.wants_query(s):
            ex.add(s, chunks[s])
        got.append(ex.action(s)[0])
    # queries at 0, 4, 8; each runs its own first four actions
    assert got == [0, 1, 2, 3, 400, 401, 402, 403, 800, 801, 802, 803]


class _Spy:
    """A chunk source that records what the loop hands it (for the wrapper tests)."""

    wants_info = False

    def __init__(self, inner: PolicySource) -> None:
        self.inner, self.calls = inner, []

    def reset(self, obs, seed, *rest):
        assert not rest, "a learned policy's reset must not receive info"
        self.inner.reset(obs, seed)

    def observe(self, obs):
        self.inner.observe(obs)

    def predict(self, obs, *rest):
        assert not rest, "a learned policy must not receive info"
        self.calls.append((obs, self.inner.history[0]))
        return self.inner.predict(obs)


def test_learned_policy_sees_observations_only_and_training_padding(smoke, act_file):
    import sim
    from corract.policies.io import load_policy

    policy = load_policy(act_file)
    gap = 3
    spy = _Spy(PolicySource(policy, gap))
    env = sim.make_env("standard", config=smoke.sim, episode_seconds=1.0)
    try:
        trace = run_episode(env, spy, Executor(latency=0, aggregate=True), seed=4)
    finally:
        env.close()
    with pytest.raises(RuntimeError, match="must not receive info"):
        spy.inner.predict(spy.calls[0][0], {"target_pose": 0})
    n = trace.steps
    # the previous frame is exactly the one the frame-pair cache pairs with step t
    prev = pair_indices(np.array([n]), gap, 2)["prev_index"]
    frames = [obs for obs, _ in spy.calls]
    for t, (_, prev_obs) in enumerate(spy.calls):
        assert prev_obs is frames[prev[t]]
    assert len(trace.chunks) == n and trace.chunks[0][1].shape == (policy.features.chunk_size, 7)


def test_wrong_image_size_is_a_clear_error(smoke, act_file):
    import sim
    from corract.policies.io import load_policy

    env = sim.make_env("standard", config=smoke.sim, image_height=96, image_width=128)
    try:
        src = PolicySource(load_policy(act_file), 1)
        obs, _ = env.reset(seed=0)
        with pytest.raises(ValueError, match=r"renders 96x128 but policy act was trained on 48x64"):
            src.reset(obs, 0)
    finally:
        env.close()


def _eval(args: list[str]):
    return runner.invoke(app, ["eval", *args, "--profile", "smoke", "--no-track"])


@pytest.mark.slow
def test_rows_are_identical_for_one_and_two_workers(tmp_path, act_file):
    common = ["--policy", "act", "--checkpoint", str(act_file), "--latency-ms", "250"]
    common += ["--scenario", "standard", "--episodes", "2", "--seed", "7"]
    for w in (1, 2):
        res = _eval([*common, "--workers", str(w), "--out", str(tmp_path / f"w{w}")])
        assert res.exit_code == 0, res.output
    a = pd.read_parquet(tmp_path / "w1" / "episodes.parquet").drop(columns="wall_seconds")
    b = pd.read_parquet(tmp_path / "w2" / "episodes.parquet").drop(columns="wall_seconds")
    pd.testing.assert_frame_equal(a, b)
    assert (a["latency_steps"] == 3).all() and (a["latency_ms"] == 250.0).all()
    metrics = json.loads((tmp_path / "w2" / "metrics.json").read_text())
    assert metrics["episodes"] == 2 and len(metrics["success_ci95"]) == 2
    assert sorted(p.name for p in (tmp_path / "w2" / "traces").iterdir()) == [
        "seed7.npz",
        "seed8.npz",
    ]


def _spec(smoke, act_file, n: int):
    from corract.evaluate import EvalSpec

    seeds = tuple(range(7, 7 + n))
    return EvalSpec("act", str(act_file), "standard", (None,), seeds, smoke.sim, 1, 0.0, record=0)


@pytest.mark.slow
def test_this_process_is_one_of_the_workers(smoke, act_file):
    """With 2 workers one process is spawned and this one runs episodes too (while the other
    starts); rows come back in episode order, and nothing is left running."""
    import os
    import threading

    from corract import evaluate as ev

    threads = threading.active_count()
    out = ev.evaluate(_spec(smoke, act_file, 4), workers=2)
    assert [r["index"] for r in out] == [0, 1, 2, 3]
    assert [r["row"]["seed"] for r in out] == [7, 8, 9, 10]
    pids = [r["pid"] for r in out]
    assert os.getpid() in pids and len(set(pids)) == 2, pids  # both processes ran episodes
    assert ev._WORKER == {} and threading.active_count() == threads


def test_an_error_in_a_worker_stops_the_evaluation(smoke, act_file, tmp_path):
    import threading

    from corract import evaluate as ev

    spec = dataclasses.replace(_spec(smoke, act_file, 3), checkpoint=str(tmp_path / "none.ckpt"))
    threads = threading.active_count()
    with pytest.raises(FileNotFoundError):
        ev.evaluate(spec, workers=2)
    # nothing left behind: the thread has ended and the worker state is cleared
    assert ev._WORKER == {} and threading.active_count() == threads


@pytest.mark.slow
def test_a_worker_that_dies_fails_the_evaluation_instead_of_hanging(smoke, act_file):
    """A spawned worker killed mid-run (as the kernel's OOM killer would) fails its episode with
    BrokenProcessPool; multiprocessing.Pool would wait for that episode for ever."""
    import multiprocessing
    import os
    import signal
    from concurrent.futures.process import BrokenProcessPool

    from corract import evaluate as ev

    def kill_the_other_worker(result):
        for child in multiprocessing.active_children():
            os.kill(child.pid, signal.SIGKILL)

    with pytest.raises(BrokenProcessPool):
        ev.evaluate(_spec(smoke, act_file, 4), workers=2, progress=kill_the_other_worker)
    assert ev._WORKER == {}


def test_params_inference_applies_at_evaluation(tmp_path, act_file):
    """The policy file stores the settings it was trained with (aggregation on); `corract eval`
    executes with params' `inference` instead, and records what it used."""
    params = tmp_path / "params.yaml"
    write_params(params, "smoke", ["inference.temporal_agg=false", "inference.n_action_steps=5"])
    common = ["--policy", "act", "--checkpoint", str(act_file), "--latency-ms", "0"]
    common += ["--scenario", "standard", "--episodes", "1", "--seed", "7", "--workers", "1"]
    runs = {
        "stored": ["--profile", "smoke"],
        "params": ["--params", str(params)],
    }
    rows = {}
    for name, how in runs.items():
        res = runner.invoke(
            app, ["eval", *common, *how, "--out", str(tmp_path / name), "--no-track"]
        )
        assert res.exit_code == 0, res.output
        rows[name] = pd.read_parquet(tmp_path / name / "episodes.parquet").iloc[0]
    stored, queued = rows["stored"], rows["params"]
    assert stored["temporal_agg"] and stored["n_action_steps"] == 1
    assert not queued["temporal_agg"] and queued["n_action_steps"] == 5
    steps = round(stored["episode_seconds"] * stored["control_hz"])
    assert stored["chunks"] == steps  # a query every step
    assert queued["chunks"] == -(-round(queued["episode_seconds"] * queued["control_hz"]) // 5)
    metrics = json.loads((tmp_path / "params" / "metrics.json").read_text())
    assert metrics["execution"] == {
        "temporal_agg": False,
        "agg_k": None,
        "agg_convention": "paper",
        "n_action_steps": 5,
    }


def test_expert_through_eval_matches_sim_rollout(tmp_path):
    res = _eval(
        [
            "--policy",
            "expert",
            "--episodes",
            "2",
            "--seed",
            "3",
            "--workers",
            "1",
            "--out",
            str(tmp_path / "ev"),
        ]
    )
    assert res.exit_code == 0, res.output
    rows = pd.read_parquet(tmp_path / "ev" / "episodes.parquet")
    roll = runner.invoke(
        app, ["sim", "rollout", "--episodes", "2", "--seed", "3", "--json", "--profile", "smoke"]
    )
    assert roll.exit_code == 0, roll.output
    ref = json.loads(roll.stdout)["per_episode"]
    assert list(rows["success"]) == [r["success"] for r in ref]
    np.testing.assert_allclose(rows["masd_j2"], [r["masd"]["j2"] for r in ref], rtol=1e-6)
    assert (rows["latency_steps"] == 0).all()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--policy", "act", "--checkpoint", "nope.ckpt"], "no policy checkpoint"),
        (["--policy", "expert", "--scenario", "moon"], "unknown scenario 'moon'"),
        (["--policy", "expert", "--scenario", "standard", "--cell", "1"], "has no grid cells"),
        (["--policy", "act", "--checkpoint", "ACT"], "no latency measurement"),  # no bench run
        (["--policy", "expert", "--address", "tcp://127.0.0.1:1"], "only with --runner dask"),
        (["--policy", "expert", "--runner", "slurm"], "runner.kind: expected one of"),
    ],
)
def test_bad_input_is_a_clear_error_and_writes_nothing(
    tmp_path, monkeypatch, act_file, args, message
):
    params = write_params(tmp_path / "smoke.yaml", "smoke")
    monkeypatch.chdir(tmp_path)  # paths resolve against the working directory: no bench here
    args = [str(act_file) if a == "ACT" else a for a in args]
    out = tmp_path / "out"
    res = runner.invoke(
        app, ["eval", *args, "--out", str(out), "--params", params.source, "--no-track"]
    )
    assert res.exit_code != 0
    assert message in str(res.exception) + res.output
    assert not out.exists()


def test_a_policy_of_another_image_size_is_refused(tmp_path):
    paper = compose_params("paper")  # 480x640 images; the smoke bench renders 48x64
    torch.manual_seed(0)
    policy = make_policy(
        "act", compose_params("smoke").policy_config("act"), features_from_params(paper, 7), None
    )
    path = save_policy(policy, tmp_path / "act480.ckpt")
    out = tmp_path / "out"
    res = _eval(
        ["--policy", "act", "--checkpoint", str(path), "--latency-ms", "0", "--out", str(out)]
    )
    assert res.exit_code != 0
    assert "trained on 480x640 images but the bench renders 48x64" in str(res.exception)
    assert not out.exists()


def test_an_eval_run_is_tracked_in_mlflow(tmp_path, monkeypatch):
    import mlflow

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    out = tmp_path / "ev"
    args = ["eval", "--policy", "expert", "--episodes", "1", "--seed", "2", "--workers", "1"]
    res = runner.invoke(app, [*args, "--out", str(out), "--profile", "smoke"])
    assert res.exit_code == 0, res.output
    mlflow.set_tracking_uri(uri)
    runs = mlflow.search_runs(experiment_names=["corract"])
    assert list(runs["tags.mlflow.runName"]) == ["eval-expert-standard-smoke"]
    run = runs.iloc[0]
    assert run["tags.kind"] == "eval" and run["params.scenario"] == "standard"
    assert (
        run["metrics.success_rate"]
        == json.loads((out / "metrics.json").read_text())["success_rate"]
    )
    files = {a.path for a in mlflow.MlflowClient(uri).list_artifacts(run["run_id"])}
    assert {"metrics.json", "episodes.parquet", "traces", "videos"} <= files


def test_diffusion_policy_runs_its_queue_through_the_loop(smoke):
    """DP (two observation steps, no aggregation) under latency: chunks of n_action_steps."""
    import sim

    torch.manual_seed(0)
    dp = make_policy("dp", smoke.policy_config("dp"), features_from_params(smoke, 7), None).eval()
    aggregate, steps = dp.execution
    assert not aggregate and steps == smoke.policy_config("dp").n_action_steps
    env = sim.make_env("standard", config=smoke.sim, episode_seconds=1.5)
    try:
        ex = Executor(latency=2, aggregate=aggregate, n_action_steps=steps)
        trace = run_episode(env, PolicySource(dp, smoke.data.pair_gap), ex, seed=1)
    finally:
        env.close()
    starts = [t for t, _ in trace.chunks]
    # one inference at a time, each asked for L = 2 steps before the queue runs out
    assert starts == list(range(0, trace.steps, max(2, steps - 2)))
    assert all(c.shape == (steps, 7) for _, c in trace.chunks)
    # the arm held its start pose until the first chunk arrived at step 2
    np.testing.assert_array_equal(trace.actions[0], trace.qpos[0])
    np.testing.assert_array_equal(trace.actions[2], trace.chunks[0][1][2])


@pytest.mark.parametrize("choice", ["random", "nearest"])
def test_the_evaluated_expert_takes_the_demonstrations_fin_rule(tmp_path, monkeypatch, choice):
    """`corract eval --policy expert` and `sim rollout` run the expert with data.expert_feature
    and data.expert_brake_seconds, as the demonstrations were recorded, so its row is the
    demonstrator's success."""
    import sim
    import sim.rollout
    from corract import evaluate
    from pipeline.commands import eval as eval_cmd

    params = tmp_path / "params.yaml"
    write_params(
        params, "smoke", [f"data.expert_feature={choice}", "data.expert_brake_seconds=1.5"]
    )
    seen: dict = {}

    def capture_spec(spec, workers, progress):
        seen["spec"] = spec
        raise RuntimeError("captured")  # stop before any episode runs

    monkeypatch.setattr(eval_cmd, "_run_with_progress", capture_spec)
    res = runner.invoke(
        app,
        [
            "eval",
            "--policy",
            "expert",
            "--params",
            str(params),
            "--no-track",
            "--out",
            str(tmp_path / "ev"),
        ],
    )
    assert isinstance(res.exception, RuntimeError), res.output
    evaluate._init_worker(seen["spec"])  # what every worker process builds
    source, env = evaluate._WORKER["source"], evaluate._WORKER["env"]
    obs, info = env.reset(seed=0)
    source.reset(obs, 0, info)
    assert source.expert.settings.feature_choice == choice
    assert source.expert.settings.brake_seconds == 1.5

    def capture_expert(make_env, make_expert, seeds, **kw):
        seen["expert"] = make_expert(make_env(seeds[0]), seeds[0])
        return []

    monkeypatch.setattr(sim.rollout, "run_rollouts", capture_expert)
    runner.invoke(app, ["sim", "rollout", "--params", str(params), "--json"])
    assert seen["expert"].settings.feature_choice == choice
    assert seen["expert"].settings.brake_seconds == 1.5
