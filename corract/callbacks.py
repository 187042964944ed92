"""Lightning callbacks of `corract.train`: the per-epoch summary line and throughput, and the
closed-loop evaluation during training (`eval/success`)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import lightning as L
import torch
from lightning.pytorch.callbacks import Callback
from torch import nn

from corract.config import Params

# Loss components shown in the per-epoch summary line, in this order (when a policy has them).
_SUMMARY_ORDER = ("l1", "kl", "mse")


class EpochSummary(Callback):
    """Measures training throughput and prints one line per epoch.

    `epoch 3/20 train_loss 0.123 val_loss 0.145 l1 0.100 kl 0.002 12.3 samples/s`

    Throughput counts the training samples of the epoch over the wall time from the epoch's start
    to its last optimizer step, data loading included and validation excluded; it is logged as
    `train/samples_per_s` (all ranks together under DDP). The history and totals are saved in
    Lightning checkpoints, so a resumed run reports every epoch (an epoch that a kill cut
    short counts its samples and time from the resume on).
    """

    def __init__(self) -> None:
        self.history: list[dict[str, float]] = []
        self.train_seconds = 0.0
        self.train_samples = 0
        self._t0 = 0.0
        self._t_last = 0.0
        self._samples = 0

    def state_dict(self) -> dict[str, Any]:
        return {
            "history": self.history,
            "train_seconds": self.train_seconds,
            "train_samples": self.train_samples,
        }

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.history = list(state_dict["history"])
        self.train_seconds = float(state_dict["train_seconds"])
        self.train_samples = int(state_dict["train_samples"])

    def on_train_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._t0 = self._t_last = time.perf_counter()
        self._samples = 0

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        # A run resumed mid-epoch continues that epoch without on_train_epoch_start.
        self.on_train_epoch_start(trainer, pl_module)

    def on_train_batch_end(
        self, trainer: L.Trainer, pl_module: L.LightningModule, outputs: Any, batch: Any, idx: int
    ) -> None:
        self._samples += int(batch["qpos"].shape[0]) * trainer.world_size
        self._t_last = time.perf_counter()

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        seconds = max(self._t_last - self._t0, 1e-9)
        rate = self._samples / seconds
        self.train_seconds += seconds
        self.train_samples += self._samples
        pl_module.log("train/samples_per_s", rate, on_epoch=True, rank_zero_only=True)
        train = pl_module.epoch_means("train")
        # Validation of this epoch ran before this hook (if it ran at all).
        val = (
            pl_module.epoch_means("val")
            if pl_module.val_done_at_step == trainer.global_step
            else {}
        )
        row = {"epoch": trainer.current_epoch + 1, "samples_per_s": rate}
        row.update({f"train_{k}": v for k, v in train.items()})
        row.update({f"val_{k}": v for k, v in val.items()})
        self.history.append(row)
        if trainer.is_global_zero:
            line = summary_line(row, trainer.max_epochs or 0)
            bar = trainer.progress_bar_callback
            bar.print(line) if bar is not None else print(line, flush=True)


class ClosedLoopEval(Callback):
    """Every `every` epochs, a short closed-loop evaluation of the policy being trained.

    The policy (its training weights; DP's EMA weights, as it samples with them) is saved to a
    temporary file with `save_policy` and run by `corract.evaluate.evaluate` (`eval.workers`
    workers: this process and the others spawned, as `corract eval` runs) for `episodes` seeds
    from `train.eval_seed_offset` on `scenario`, latency 0. The success rate is logged as
    `eval/success` at the global step, on rank zero, and kept in `history` ((step, rate) pairs).
    Validation seeds, disjoint from the demonstrations' and from `corract eval`'s test seeds
    (checked when params load).

    The evaluation must not change training: torch's thread count (the worker sets 1) and the
    random states it draws from are restored, and the policy returns to training mode.
    """

    def __init__(self, params: Params, every: int, episodes: int, scenario: str) -> None:
        self.params, self.every, self.episodes, self.scenario = params, every, episodes, scenario
        self.history: list[tuple[int, float]] = []

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if self.every < 1 or (trainer.current_epoch + 1) % self.every or not trainer.is_global_zero:
            return
        rate = self.evaluate(pl_module.policy)
        self.history.append((trainer.global_step, rate))
        for logger in trainer.loggers:
            logger.log_metrics({"eval/success": rate}, step=trainer.global_step)

    def evaluate(self, policy: nn.Module) -> float:
        """Success rate of `policy` over the episodes (see the class docstring)."""
        import random
        import tempfile

        import numpy as np

        from corract.evaluate import EvalSpec, evaluate
        from corract.policies import save_policy

        p = self.params
        was_training, threads = policy.training, torch.get_num_threads()
        py_state, np_state = random.getstate(), np.random.get_state()
        try:
            with tempfile.TemporaryDirectory() as tmp, torch.random.fork_rng():
                path = save_policy(policy.eval(), Path(tmp) / "policy.ckpt")
                spec = EvalSpec(
                    policy=policy.name,
                    checkpoint=str(path),
                    scenario=self.scenario,
                    cells=(None,),
                    seeds=tuple(p.train.eval_seed_offset + i for i in range(self.episodes)),
                    sim=p.sim,
                    gap=p.data.pair_gap,
                    latency_ms=0.0,
                    spacecraft=p.spacecraft,
                    keep_traces=0,
                    record=0,
                    inference=p.inference,
                )
                rows = [r["row"] for r in evaluate(spec, workers=p.eval.workers)]
        finally:
            policy.train(was_training)
            torch.set_num_threads(threads)
            random.setstate(py_state)
            np.random.set_state(np_state)
        return sum(r["success"] for r in rows) / len(rows)


def summary_line(row: dict[str, float], max_epochs: int) -> str:
    """`epoch 3/20 train_loss 0.123 val_loss 0.145 l1 0.1 kl 0.002 12.3 samples/s`."""
    parts = [f"epoch {int(row['epoch'])}/{max_epochs}", f"train_loss {row['train_loss']:.4g}"]
    if "val_loss" in row:
        parts.append(f"val_loss {row['val_loss']:.4g}")
    parts += [f"{k} {row[f'train_{k}']:.4g}" for k in _SUMMARY_ORDER if f"train_{k}" in row]
    parts.append(f"{row['samples_per_s']:.1f} samples/s")
    return " ".join(parts)
