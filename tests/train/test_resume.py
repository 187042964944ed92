"""Resumable training at smoke sizes: a run killed part way resumes from its last Lightning
checkpoint (not from step 0) and ends with the planned number of steps; a longer plan continues a
finished run; another configuration, an unreadable file or `train.resume: false` start fresh and
say why."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import textwrap
from pathlib import Path

import lightning as L
import pytest
import torch

from corract.resume import checkpoint_dir
from corract.train import fit

# 30 training frames at batch 8: 4 steps an epoch, so 3 epochs plan 12 steps
EPOCHS, PLANNED = 3, 12

_KILLED_RUN = """
import dataclasses, os, sys
import lightning as L
from corract.compose import compose_params
from corract.train import fit

pairs, out, every, kill_at = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
params = compose_params("smoke")
params = dataclasses.replace(
    params, train=dataclasses.replace(params.train, checkpoint_every_n_steps=every)
)

class Kill(L.Callback):
    # before ModelCheckpoint's own hook at this step (Lightning runs checkpoint callbacks last)
    def on_train_batch_end(self, trainer, *args):
        if trainer.global_step == kill_at:
            os._exit(17)  # no cleanup, no exception handling: as SIGKILL

fit(params, "act", pairs, out, epochs=EPOCHS, progress=False, callbacks=[Kill()])
""".replace("EPOCHS", str(EPOCHS))


# `corract train run` killed at a step (as SIGKILL): fit gets one more callback, nothing else
_KILLED_CLI = """
import os, sys
import lightning as L
import corract.train as train
from pipeline.cli import app

kill_at = int(sys.argv[1])

class Kill(L.Callback):
    def on_train_batch_end(self, trainer, *args):
        if trainer.global_step == kill_at:
            os._exit(17)

fit = train.fit
train.fit = lambda *a, **k: fit(*a, **{**k, "callbacks": [Kill()]})
app(sys.argv[2:], prog_name="corract")
"""


class _FirstStep(L.Callback):
    """The global step at the first training batch of this process."""

    def __init__(self) -> None:
        self.first: int | None = None

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        if self.first is None:
            self.first = trainer.global_step


def _with_train(params, **changes):
    return dataclasses.replace(params, train=dataclasses.replace(params.train, **changes))


def test_killed_run_resumes_from_its_last_checkpoint(tmp_path, smoke_params, pairs_path, capfd):
    script = tmp_path / "killed_run.py"
    script.write_text(textwrap.dedent(_KILLED_RUN))
    out = tmp_path / "act.ckpt"
    every, kill_at = 3, 7  # checkpoints at steps 3 and 6; killed mid-epoch at step 7
    killed = subprocess.run(
        [sys.executable, str(script), str(pairs_path), str(out), str(every), str(kill_at)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert killed.returncode == 17, killed.stderr[-3000:]
    last = checkpoint_dir(out) / "last.ckpt"
    assert not out.exists() and last.exists()
    saved = torch.load(last, map_location="cpu", weights_only=True)  # the project's own load
    assert saved["global_step"] == 6
    assert saved["hyper_parameters"]["resume_key"]["policy"] == "act"

    first = _FirstStep()
    params = _with_train(smoke_params, checkpoint_every_n_steps=every)
    capfd.readouterr()
    result = fit(params, "act", pairs_path, out, epochs=EPOCHS, progress=False, callbacks=[first])
    assert f"act: resuming from {last} at step 6" in capfd.readouterr().out
    assert first.first == 6  # not from zero
    m = result.metrics
    assert m["steps"] == PLANNED and m["resumed_from_step"] == 6
    assert m["epochs"] == EPOCHS  # the killed process's finished epoch came with the checkpoint
    final = torch.load(last, map_location="cpu", weights_only=True)
    assert final["global_step"] == PLANNED  # the finished state is saved too


def test_longer_plan_continues_and_other_config_starts_fresh(
    tmp_path, smoke_params, pairs_path, capfd
):
    out = tmp_path / "act.ckpt"
    last = checkpoint_dir(out) / "last.ckpt"
    run = dict(epochs=EPOCHS, progress=False)  # max_steps decides: smoke plans 1 epoch
    a = fit(smoke_params, "act", pairs_path, out, max_steps=2, **run)
    assert a.metrics["steps"] == 2 and a.metrics["resumed_from_step"] == 0

    first = _FirstStep()
    b = fit(smoke_params, "act", pairs_path, out, max_steps=5, callbacks=[first], **run)
    assert first.first == 2 and b.metrics["steps"] == 5 and b.metrics["resumed_from_step"] == 2

    # a shorter plan than the checkpoint's progress trains afresh (never exports the longer run)
    capfd.readouterr()
    short = fit(smoke_params, "act", pairs_path, out, max_steps=3, **run)
    assert short.metrics["steps"] == 3 and short.metrics["resumed_from_step"] == 0
    assert "it is 5 steps in, past this run's max_steps 3" in capfd.readouterr().out
    fit(smoke_params, "act", pairs_path, out, epochs=2, progress=False)  # 8 steps, 2 epochs
    capfd.readouterr()
    one = fit(smoke_params, "act", pairs_path, out, epochs=1, progress=False)
    assert one.metrics["steps"] == 4 and one.metrics["resumed_from_step"] == 0
    assert "it is 2 epochs in, past this run's 1" in capfd.readouterr().out

    capfd.readouterr()
    recipe = dataclasses.replace(smoke_params.train.recipe["act"], lr=3e-4)
    other = _with_train(smoke_params, recipe={**smoke_params.train.recipe, "act": recipe})
    c = fit(other, "act", pairs_path, out, max_steps=1, progress=False)
    said = capfd.readouterr().out
    assert c.metrics["steps"] == 1 and c.metrics["resumed_from_step"] == 0
    assert f"act: not resuming from {last}: made with another configuration" in said
    assert "recipe.lr differ" in said and "training from scratch" in said

    last.write_bytes(last.read_bytes()[:1000])  # as if killed while the file was written
    d = fit(smoke_params, "act", pairs_path, out, max_steps=1, progress=False)
    assert d.metrics["resumed_from_step"] == 0 and "unreadable" in capfd.readouterr().out

    e = fit(_with_train(smoke_params, resume=False), "act", pairs_path, out, max_steps=1,
            progress=False)  # fmt: skip
    assert e.metrics["resumed_from_step"] == 0
    assert "train.resume: false" in capfd.readouterr().out


@pytest.mark.parametrize("name", ["dp"])
def test_resumed_scheduler_and_ema_continue(name, tmp_path, smoke_params, pairs_path):
    """DP: the cosine schedule and the EMA step counter come back with the checkpoint."""
    out = tmp_path / f"{name}.ckpt"
    fit(smoke_params, name, pairs_path, out, max_steps=2, epochs=EPOCHS, progress=False)
    r = fit(smoke_params, name, pairs_path, out, max_steps=3, epochs=EPOCHS, progress=False)
    assert r.metrics["resumed_from_step"] == 2 and int(r.policy.ema_step) == 3
    saved = torch.load(checkpoint_dir(out) / "last.ckpt", map_location="cpu", weights_only=True)
    assert saved["lr_schedulers"][0]["last_epoch"] == 3
    assert Path(out).exists()


def test_killed_cli_run_logs_on_to_its_own_mlflow_run(tmp_path, pairs_path, monkeypatch):
    """A tracked `corract train run` killed part way and run again: one MLflow run holds every
    step's loss, FINISHED, and is the run the policy file names (the report's learning curves
    read it), not a second run that starts at the resumed step."""
    from mlflow import MlflowClient
    from typer.testing import CliRunner

    from corract.policies.io import training_run_id
    from corract.report.curves import from_mlflow
    from pipeline import tracking
    from pipeline.cli import app

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"  # its own store: one training's runs only
    tracking.ensure_experiment(uri)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    params_file, out = tmp_path / "params.yaml", tmp_path / "act.ckpt"
    use = ["params", "use", "smoke", "--set", "train.checkpoint_every_n_steps=3"]
    res = CliRunner().invoke(app, [*use, "--out", str(params_file)])
    assert res.exit_code == 0, res.output
    args = ["train", "run", "--policy", "act", "--params", str(params_file), "--epochs"]
    args += [str(EPOCHS), "--pairs", str(pairs_path), "--out", str(out), "--no-progress"]
    script = tmp_path / "killed_cli.py"
    script.write_text(textwrap.dedent(_KILLED_CLI))
    killed = subprocess.run(
        [sys.executable, str(script), "8", *args], capture_output=True, text=True, timeout=600
    )
    assert killed.returncode == 17, killed.stderr[-3000:]
    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name(tracking.EXPERIMENT)
    (first,) = client.search_runs([exp.experiment_id])
    assert first.info.status == "RUNNING"  # killed: nothing marked it

    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "resuming from" in res.output and "at step 6" in res.output
    (run,) = client.search_runs([exp.experiment_id])  # no second run
    assert run.info.run_id == first.info.run_id and run.info.status == "FINISHED"
    assert training_run_id(out) == run.info.run_id
    hist = client.get_metric_history(run.info.run_id, "train/loss_step")
    assert sorted({m.step for m in hist}) == list(range(PLANNED))  # both processes' steps
    assert len(hist) > PLANNED  # step 6 was logged by the killed process and again

    curves = from_mlflow(uri, "smoke", run_ids={"act": run.info.run_id})
    steps, values = curves.series["act"]["train_loss"]
    assert steps.tolist() == list(range(PLANNED))  # one value a step: the last logged
    twice = sorted((m for m in hist if m.step == 6), key=lambda m: m.timestamp)
    assert values[6] == twice[-1].value
