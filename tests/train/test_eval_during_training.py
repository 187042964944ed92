"""Closed-loop evaluation during training (`train.eval_every_epochs`): logged as eval/success at
the step, and training unchanged by it (threads, random streams)."""

from __future__ import annotations

import csv
import dataclasses

import torch
from lightning.pytorch.loggers import CSVLogger

from corract.train import fit


def test_eval_every_epoch_is_logged_at_the_step(tmp_path, smoke_params, pairs_path):
    sim = dataclasses.replace(smoke_params.sim, episode_seconds=1.0)  # 10 control steps
    train = dataclasses.replace(
        smoke_params.train, eval_every_epochs=1, eval_episodes=2, eval_scenario="standard"
    )
    params = dataclasses.replace(smoke_params, sim=sim, train=train)
    logger = CSVLogger(tmp_path / "logs", name="run")
    threads = torch.get_num_threads()
    run = dict(epochs=2, progress=False)
    result = fit(params, "act", pairs_path, tmp_path / "act.ckpt", loggers=[logger], **run)
    assert torch.get_num_threads() == threads  # the in-process worker's 1 thread was undone
    assert result.metrics["steps"] == 8 and result.metrics["eval_success"] in (0.0, 0.5, 1.0)
    with open(f"{logger.log_dir}/metrics.csv") as f:
        rows = [r for r in csv.DictReader(f) if r.get("eval/success")]
    got = [(int(r["step"]), float(r["eval/success"])) for r in rows]
    assert [step for step, _ in got] == [4, 8] and got[-1][1] == result.metrics["eval_success"]

    # the same run without the evaluations: the same losses in epoch 2 (the evaluation after
    # epoch 1 drew from no stream that training uses)
    plain = fit(smoke_params, "act", pairs_path, tmp_path / "plain.ckpt", **run)
    assert plain.metrics["train_loss"] == result.metrics["train_loss"]
    assert plain.metrics["val_loss"] == result.metrics["val_loss"]
