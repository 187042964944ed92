"""Training the real registered policies on a tiny synthetic cache (smoke sizes), the checkpoint
they leave, the `corract train run` command and its MLflow run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from corract.policies.registry import registered_policies
from corract.train import FitResult, fit

STEPS = 2  # optimizer steps per run: an epoch has 4 (30 frames, batch 8): runs stop mid-epoch


@pytest.fixture(scope="module")
def runs(tmp_path_factory, smoke_params, pairs_path) -> dict[str, FitResult]:
    out = tmp_path_factory.mktemp("models")
    return {
        name: fit(
            smoke_params, name, pairs_path, out / f"{name}.ckpt", max_steps=STEPS, progress=False
        )
        for name in registered_policies()
    }


def _val_obs(params, pairs_path, prev_cameras) -> dict:
    from corract.train import make_datamodule

    dm = make_datamodule(params, pairs_path, prev_cameras)
    dm.setup()
    batch = next(iter(dm.val_dataloader()))
    cut = lambda v: {c: x[:2] for c, x in v.items()} if isinstance(v, dict) else v[:2]
    return {k: cut(batch[k]) for k in ("qpos", "prev_qpos", "images", "prev_images")}  # B = 2


def _predict(policy, obs: dict) -> torch.Tensor:
    policy.eval()
    policy.reset()
    torch.manual_seed(123)  # Diffusion Policy samples noise at inference
    with torch.no_grad():
        return policy.predict_action_chunk(obs)


@pytest.mark.parametrize("name", registered_policies())
def test_each_policy_trains_and_its_checkpoint_reproduces_it(runs, name, smoke_params, pairs_path):
    from corract.policies import load_policy

    result = runs[name]
    m = result.metrics
    assert m["steps"] == STEPS and m["policy"] == name and m["profile"] == "smoke"
    assert m["train_samples"] == STEPS * smoke_params.train.batch_size
    assert not torch.are_deterministic_algorithms_enabled()  # fit restored the global flag
    for key in ("train_loss", "val_loss", "samples_per_s", "wall_s"):
        assert np.isfinite(m[key]) and m[key] >= 0, key
    assert 0.0 <= m["cpu_steal"] <= 1.0  # the hypervisor's share of the CPU meanwhile (Linux)
    assert m["params"] == sum(p.numel() for p in result.policy.parameters() if p.requires_grad)
    assert json.loads(result.checkpoint.with_suffix(".json").read_text()) == pytest.approx(m)

    payload = torch.load(result.checkpoint, map_location="cpu", weights_only=True)
    assert payload["extra"]["metrics"]["steps"] == STEPS
    loaded = load_policy(result.checkpoint)
    obs = _val_obs(smoke_params, pairs_path, result.policy.prev_cameras)
    expected = _predict(result.policy, obs)
    b, _, dim = expected.shape  # (B, chunk, action_dim); DP's chunk is its horizon
    assert (b, dim) == (len(obs["qpos"]), result.policy.features.action_dim)
    assert torch.isfinite(expected).all()
    torch.testing.assert_close(_predict(loaded, obs), expected, rtol=0, atol=0)


def test_cli_run_is_tracked_and_reproduces_the_seeded_fit(
    runs, tmp_path, smoke_params, pairs_path, mlflow_uri, monkeypatch
):
    """`corract train run` with the same seed and data as `fit` above: identical weights and
    losses (CPU determinism), the MLflow run in the temporary store with params, metrics and the
    checkpoint artifact."""
    from mlflow import MlflowClient

    from pipeline import tracking
    from pipeline.cli import app

    monkeypatch.setenv("MLFLOW_TRACKING_URI", mlflow_uri)
    out = tmp_path / "act.ckpt"
    args = ["train", "run", "--policy", "act", "--profile", "smoke", "--pairs", str(pairs_path)]
    args += ["--out", str(out), "--max-steps", str(STEPS)]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "epoch 1/1 train_loss" in res.output  # the per-epoch summary line

    metrics = json.loads(out.with_suffix(".json").read_text())
    reference = runs["act"]
    assert metrics["train_loss"] == reference.metrics["train_loss"]
    assert metrics["val_loss"] == reference.metrics["val_loss"]
    state = torch.load(out, weights_only=True)["state_dict"]
    for key, value in reference.policy.state_dict().items():
        assert torch.equal(state[key], value), key

    client = MlflowClient(tracking_uri=mlflow_uri)
    exp = client.get_experiment_by_name(tracking.EXPERIMENT)
    assert exp.artifact_location.endswith("/mlartifacts")
    (run,) = client.search_runs([exp.experiment_id], "attributes.run_name = 'train-act-smoke-s0'")
    p = run.data.params
    assert p["policy_name"] == "act" and p["profile"] == "smoke" and p["seed"] == "0"
    assert p["policy.d_model"] == str(smoke_params.policy_config("act").d_model)
    assert p["train.recipe.act.lr"] == str(smoke_params.train.recipe_for("act").lr)
    assert p["data.chunk_size"] == str(smoke_params.data.chunk_size)
    assert "git_commit" in p
    got = run.data.metrics
    for key in ("train/loss_step", "train/l1_step", "train/kl_step", "val/loss", "val/l1"):
        assert key in got, key
    assert got["final/val_loss"] == pytest.approx(metrics["val_loss"])
    lr_keys = sorted(k for k in got if k.startswith("lr-"))  # LearningRateMonitor, per group
    assert len(lr_keys) == 2 and all(k.endswith(("/main", "/backbone")) for k in lr_keys), got
    assert got["final/samples_per_s"] > 0
    artifacts = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert {"act.ckpt", "act.json"} <= artifacts
    ckpt = client.download_artifacts(run.info.run_id, "act.ckpt", str(tmp_path / "dl"))
    assert torch.load(ckpt, weights_only=True)["policy"] == "act"
    # tags for grouping runs; the pair cache as the run's input, with its fingerprint
    tags = run.data.tags
    assert tags["corract.kind"] == "train" and tags["corract.policy"] == "act"
    assert tags["corract.profile"] == "smoke" and tags["corract.pipeline_run"].startswith("proc-")
    assert "mlflow.source.git.commit" in tags and "corract.load" in tags
    (inp,) = run.inputs.dataset_inputs
    assert inp.dataset.name == pairs_path.name and len(inp.dataset.digest) == 16
    assert inp.dataset.digest == tracking.pairs_dataset(pairs_path).digest


def test_unknown_policy_is_a_clear_error(pairs_path, smoke_params):
    from pipeline.cli import app

    res = CliRunner().invoke(app, ["train", "run", "--policy", "nope", "--profile", "smoke"])
    assert res.exit_code == 2
    assert "unknown policy 'nope'" in res.output and "act" in res.output
    with pytest.raises(KeyError, match="unknown policy 'nope'"):
        fit(smoke_params, "nope", pairs_path)


def test_missing_cache_is_a_clear_error(tmp_path):
    from pipeline.cli import app

    missing = tmp_path / "none.zarr"
    res = CliRunner().invoke(app, ["train", "run", "--policy", "act", "--pairs", str(missing)])
    assert res.exit_code == 2
    assert f"{missing}: frame-pair cache not found" in res.output


def test_tracking_uri_defaults_to_the_working_directory_sqlite(smoke_params, monkeypatch, tmp_path):
    from pipeline import tracking

    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.chdir(tmp_path)  # every path resolves against the working directory
    uri = tracking.tracking_uri(smoke_params)
    assert uri == f"sqlite:///{tmp_path / smoke_params.paths.mlflow_db}"
    assert tracking.artifact_location(uri) == (tmp_path.resolve() / "mlartifacts").as_uri()
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://mlflow.example:5000")
    assert tracking.tracking_uri(smoke_params) == "http://mlflow.example:5000"
    assert tracking.artifact_location("http://mlflow.example:5000") is None
    assert tracking.run_name("train", "dp", "cpu", 3) == "train-dp-cpu-s3"
    assert tracking.sqlite_path("sqlite:///rel/m.db") == Path("rel/m.db")
    assert tracking.sqlite_path("sqlite:////abs/m.db") == Path("/abs/m.db")


def test_a_run_that_fails_is_marked_failed(tmp_path, mlflow_uri, monkeypatch):
    """A folder that is not a pair cache: a clear error naming it, and the MLflow run FAILED."""
    from mlflow import MlflowClient

    from pipeline import tracking
    from pipeline.cli import app

    monkeypatch.setenv("MLFLOW_TRACKING_URI", mlflow_uri)
    bogus = tmp_path / "not-pairs.zarr"
    bogus.mkdir()
    args = ["train", "run", "--policy", "corract", "--profile", "smoke", "--pairs", str(bogus)]
    res = CliRunner().invoke(app, [*args, "--out", str(tmp_path / "c.ckpt")])
    assert res.exit_code != 0 and str(bogus) in str(res.exception)
    client = MlflowClient(tracking_uri=mlflow_uri)
    exp = client.get_experiment_by_name(tracking.EXPERIMENT)
    (run,) = client.search_runs(
        [exp.experiment_id], "attributes.run_name = 'train-corract-smoke-s0'"
    )
    assert run.info.status == "FAILED"
    assert not (tmp_path / "c.ckpt").exists()


def test_pipeline_run_id_is_shared_by_one_invocation(monkeypatch):
    """Every run of one `dvc exp run` (DVC_EXP_NAME) or a user-set id shares one tag; a process
    outside DVC gets an id of its own."""
    from pipeline import tracking

    monkeypatch.delenv("CORRACT_PIPELINE_RUN", raising=False)
    monkeypatch.delenv("DVC_EXP_NAME", raising=False)
    alone = tracking.pipeline_run_id()
    assert alone.startswith("proc-") and alone == tracking.pipeline_run_id()
    monkeypatch.setenv("DVC_EXP_NAME", "sunny-gaze")
    assert tracking.pipeline_run_id() == "exp-sunny-gaze"
    monkeypatch.setenv("CORRACT_PIPELINE_RUN", "sweep-7")
    assert tracking.pipeline_run_id() == "sweep-7"


def test_stages_under_one_dvc_process_share_the_pipeline_run(tmp_path):
    """Two commands started (through a shell, as DVC does) by one process named `dvc` report the
    same id, which differs from a second such process's."""
    import os
    import subprocess
    import sys

    dvc = tmp_path / "dvc"  # stands in for the dvc executable: only its name matters
    dvc.write_text(
        f"#!{sys.executable}\n"
        "import subprocess, sys\n"
        "code = 'from pipeline import tracking; print(tracking.pipeline_run_id())'\n"
        "for _ in range(2):\n"
        "    subprocess.run(['sh', '-c', f'{sys.executable} -c \"{code}\"'], check=True)\n"
    )
    dvc.chmod(0o755)
    env = {k: v for k, v in os.environ.items() if k not in ("CORRACT_PIPELINE_RUN", "DVC_EXP_NAME")}
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[2])
    runs = [
        subprocess.run(
            [str(dvc)], env=env, capture_output=True, text=True, check=True
        ).stdout.split()
        for _ in range(2)
    ]
    assert runs[0][0] == runs[0][1] and runs[0][0].startswith("dvc-")
    assert runs[1][0] == runs[1][1] and runs[1][0] != runs[0][0]


def test_make_datamodule_serves_train_end_padding(smoke_params, pairs_path):
    import dataclasses

    from corract.train import make_datamodule

    held = dataclasses.replace(
        smoke_params, train=dataclasses.replace(smoke_params.train, end_padding="hold")
    )
    for params, any_pad in ((smoke_params, True), (held, False)):
        dm = make_datamodule(params, pairs_path)
        dm.setup()
        pads = torch.cat([b["action_is_pad"] for b in dm.train_dataloader()])
        assert bool(pads.any()) is any_pad, params.train.end_padding


def test_a_policy_with_a_hold_head_trains_on_the_caches_labels(tmp_path, smoke_params, pairs_path):
    """`fit` serves the hold label the policy asks for, and the hold loss is logged."""
    import dataclasses

    act = dataclasses.replace(smoke_params.policy_config("act"), hold_dims=(0, 1, 2, 3, 4, 5))
    params = dataclasses.replace(smoke_params, policy={**smoke_params.policy, "act": act})
    out = tmp_path / "act.ckpt"
    m = fit(params, "act", pairs_path, out, max_steps=STEPS, progress=False).metrics
    assert np.isfinite(m["train_hold"]) and 0.0 <= m["val_hold_acc"] <= 1.0
