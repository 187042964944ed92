"""One LightningModule serving every policy, and `fit`, the function behind `corract train run`.

The module knows nothing about a particular policy: it calls `policy.compute_loss(batch)` (a dict
with `loss` and its components, e.g. `l1`, `kl` or `mse`), builds AdamW from
`policy.param_groups(lr, lr_backbone, weight_decay)` (the backbone gets its own learning rate) and
calls `policy.on_train_step_end()` after every optimizer step (Diffusion Policy updates its EMA
there). Normalisation lives in the policy (it receives the cache's `stats`), so batches reach it
raw: uint8 images, qpos and actions in joint units.

Seeding: `lightning.seed_everything(params.seed, workers=True)` before the policy is built, with
no per-policy offset. Every policy therefore sees the same train/val split (the data module is
seeded with the same value) and the same shuffling order, so differences between policies come
from the models, not from the data they happened to draw. Same seed, same data and CPU -> the same
weights and losses, bit for bit (see tests/train).

Multi-GPU: `train.accelerator`, `train.devices` and `train.strategy` come from params.yaml. For
DDP set `strategy: ddp` and `devices: N` and launch the command under torchrun, e.g.
`torchrun --nproc_per_node 4 -m pipeline.cli train run --policy corract --profile paper`;
Lightning picks up the torchrun environment. Batch size is per process, the checkpoint, metrics
file and MLflow artifacts are written by rank zero only, and the epoch summary line shows rank
zero's own averages (the logged epoch metrics are synchronised across ranks).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import lightning as L
import torch
from lightning.pytorch.callbacks import Callback, TQDMProgressBar
from torch import nn

from corract.config import REPO_ROOT, Params, TrainConfig

# Loss components shown in the per-epoch summary line, in this order (when a policy has them).
_SUMMARY_ORDER = ("l1", "kl", "mse")


class PolicyModule(L.LightningModule):
    """Wraps any registered policy for Lightning: loss logging, AdamW, EMA hook.

    Args:
        policy: a policy `nn.Module` with `compute_loss(batch) -> dict` (key `loss` plus its
            components), `param_groups(lr, lr_backbone, weight_decay) -> list[dict]` and
            `on_train_step_end()`.
        train_cfg: optimisation settings (learning rates, weight decay).
    """

    def __init__(self, policy: nn.Module, train_cfg: TrainConfig) -> None:
        super().__init__()
        self.policy = policy
        self.train_cfg = train_cfg
        # Sample-weighted sums of each loss entry over the current epoch, per stage; read by
        # EpochSummary. Kept here (not from trainer.callback_metrics) because Lightning reduces
        # the epoch metrics only after the epoch-end hooks have run.
        self.epoch_sums: dict[str, dict[str, torch.Tensor]] = {"train": {}, "val": {}}
        self.epoch_counts: dict[str, int] = {"train": 0, "val": 0}
        self.val_done_at_step = -1  # global step at which the last full validation ended

    def _step(self, batch: dict[str, Any], stage: str) -> torch.Tensor:
        out = self.policy.compute_loss(batch)
        if "loss" not in out:
            raise KeyError(f"{type(self.policy).__name__}.compute_loss must return a 'loss' entry")
        batch_size = int(batch["qpos"].shape[0])
        values = {k: v.detach() for k, v in out.items() if torch.is_tensor(v) and v.numel() == 1}
        self.log_dict(
            {f"{stage}/{k}": v for k, v in values.items()},
            on_step=stage == "train",
            on_epoch=True,
            batch_size=batch_size,
            sync_dist=stage == "val",
            prog_bar=False,
        )
        self.log(
            f"{stage}_loss", values["loss"], prog_bar=True, logger=False, batch_size=batch_size
        )
        sums = self.epoch_sums[stage]
        for k, v in values.items():
            sums[k] = sums.get(k, 0.0) + v * batch_size  # stays on the device: no sync per step
        self.epoch_counts[stage] += batch_size
        return out["loss"]

    def training_step(self, batch: dict[str, Any], batch_idx: int) -> torch.Tensor:
        return self._step(batch, "train")

    def validation_step(self, batch: dict[str, Any], batch_idx: int) -> None:
        self._step(batch, "val")

    def on_train_batch_end(self, outputs: Any, batch: Any, batch_idx: int) -> None:
        # One optimizer step per batch (no gradient accumulation), so this is the step-end hook.
        self.policy.on_train_step_end()

    def on_train_epoch_start(self) -> None:
        self.epoch_sums["train"], self.epoch_counts["train"] = {}, 0

    def on_validation_epoch_start(self) -> None:
        self.epoch_sums["val"], self.epoch_counts["val"] = {}, 0

    def on_validation_epoch_end(self) -> None:
        if not self.trainer.sanity_checking:
            self.val_done_at_step = self.global_step

    def epoch_means(self, stage: str) -> dict[str, float]:
        """Sample-weighted means of each loss entry over the stage's current epoch."""
        n = self.epoch_counts[stage]
        return {k: float(s) / n for k, s in self.epoch_sums[stage].items()} if n else {}

    def configure_optimizers(self) -> torch.optim.Optimizer:
        cfg = self.train_cfg
        groups = self.policy.param_groups(cfg.lr, cfg.lr_backbone, cfg.weight_decay)
        return torch.optim.AdamW(groups, lr=cfg.lr, weight_decay=cfg.weight_decay)


class EpochSummary(Callback):
    """Measures training throughput and prints one line per epoch.

    `epoch 3/20 train_loss 0.123 val_loss 0.145 l1 0.100 kl 0.002 12.3 samples/s`

    Throughput counts the training samples of the epoch over the wall time from the epoch's start
    to its last optimizer step, data loading included and validation excluded; it is logged as
    `train/samples_per_s` (all ranks together under DDP).
    """

    def __init__(self) -> None:
        self.history: list[dict[str, float]] = []
        self.train_seconds = 0.0
        self.train_samples = 0
        self._t0 = 0.0
        self._t_last = 0.0
        self._samples = 0

    def on_train_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._t0 = self._t_last = time.perf_counter()
        self._samples = 0

    def on_train_batch_end(
        self, trainer: L.Trainer, pl_module: L.LightningModule, outputs: Any, batch: Any, idx: int
    ) -> None:
        self._samples += int(batch["qpos"].shape[0]) * trainer.world_size
        self._t_last = time.perf_counter()

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        assert isinstance(pl_module, PolicyModule)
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


def summary_line(row: dict[str, float], max_epochs: int) -> str:
    """`epoch 3/20 train_loss 0.123 val_loss 0.145 l1 0.1 kl 0.002 12.3 samples/s`."""
    parts = [f"epoch {int(row['epoch'])}/{max_epochs}", f"train_loss {row['train_loss']:.4g}"]
    if "val_loss" in row:
        parts.append(f"val_loss {row['val_loss']:.4g}")
    parts += [f"{k} {row[f'train_{k}']:.4g}" for k in _SUMMARY_ORDER if f"train_{k}" in row]
    parts.append(f"{row['samples_per_s']:.1f} samples/s")
    return " ".join(parts)


@dataclass
class FitResult:
    """What `fit` hands back: the trained policy, its checkpoint and the metrics file's content."""

    policy: nn.Module
    checkpoint: Path | None
    metrics: dict[str, Any]
    history: list[dict[str, float]] = field(default_factory=list)


def count_parameters(module: nn.Module) -> int:
    """Trainable parameters: the model's size (DP's EMA copy does not train, so not counted)."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write JSON to a temporary sibling and rename it into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(obj, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path)


def make_datamodule(params: Params, pairs_path: Path, prev_cameras: tuple[str, ...] = ()) -> Any:
    """The frame-pair data module configured from params (data and train sections)."""
    from corract.data.dataset import PairsDataModule

    d = params.data
    return PairsDataModule(
        pairs_path,
        batch_size=params.train.batch_size,
        val_fraction=d.val_fraction,
        seed=params.seed,
        num_workers=d.loader_workers,
        prev_cameras=tuple(prev_cameras),
        in_memory=d.in_memory,
        in_memory_max_gb=d.in_memory_max_gb,
    )


def build_policy(params: Params, name: str, features: dict, stats: dict) -> nn.Module:
    """`make_policy` with the policy's typed config and the inference settings from params."""
    from corract.policies import make_policy

    return make_policy(name, params.policy_config(name), features, stats, params.inference)


@contextlib.contextmanager
def torch_flags_restored() -> Iterator[None]:
    """Restore torch's process-wide determinism flags, which `L.Trainer(deterministic=...)` sets,
    so training inside a longer process (tests, sweeps) does not change code that runs after."""
    saved = (
        torch.are_deterministic_algorithms_enabled(),
        torch.is_deterministic_algorithms_warn_only_enabled(),
        torch.backends.cudnn.benchmark,
    )
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(saved[0], warn_only=saved[1])
        torch.backends.cudnn.benchmark = saved[2]


def make_trainer(
    cfg: TrainConfig, loggers: list | None, callbacks: list[Callback], progress: bool
) -> L.Trainer:
    if progress and not sys.stdout.isatty():
        # Lightning's default (rich) bar draws only when the epoch ends if stdout is a file or a
        # pipe (a DVC stage, nohup): a tqdm bar refreshed every 20 batches shows progress there.
        callbacks = [*callbacks, TQDMProgressBar(refresh_rate=20)]
    return L.Trainer(
        max_epochs=cfg.epochs,
        max_steps=cfg.max_steps,
        accelerator=cfg.accelerator,
        devices=cfg.devices,
        strategy=cfg.strategy,
        precision=cfg.precision,
        gradient_clip_val=cfg.grad_clip if cfg.grad_clip > 0 else None,
        limit_val_batches=cfg.limit_val_batches,
        log_every_n_steps=cfg.log_every_n_steps,
        # "warn": deterministic kernels where they exist; ops without one warn instead of failing.
        deterministic="warn" if cfg.deterministic else False,
        logger=loggers or False,
        callbacks=callbacks,
        enable_checkpointing=False,  # the policy checkpoint is written by `fit` (save_policy)
        enable_progress_bar=progress,
        enable_model_summary=progress,
        num_sanity_val_steps=cfg.sanity_val_steps,
    )


def fit(
    params: Params,
    policy_name: str,
    pairs_path: str | os.PathLike | None = None,
    out: str | os.PathLike | None = None,
    *,
    epochs: int | None = None,
    max_steps: int | None = None,
    loggers: list | None = None,
    progress: bool = True,
    extra: dict[str, Any] | None = None,
) -> FitResult:
    """Train one policy on the frame-pair cache and write its checkpoint and metrics file.

    Args:
        params: resolved parameters (profile applied).
        policy_name: a registered policy name.
        pairs_path: the frame-pair cache (default: params.paths.pairs).
        out: checkpoint path (default: <models_dir>/<policy>.ckpt); the metrics JSON goes beside
            it with the suffix `.json`.
        epochs, max_steps: override params.train.
        loggers: Lightning loggers (e.g. the MLflow logger from pipeline.tracking).
        progress: show Lightning's progress bar and model summary.
        extra: stored in the checkpoint next to the weights (e.g. git commit, run id).
    """
    from corract.policies import save_policy
    from corract.policies.registry import registered_policies

    if policy_name not in registered_policies():
        raise KeyError(f"unknown policy {policy_name!r}; registered: {registered_policies()}")
    cfg = params.train
    if epochs is not None:
        cfg = dataclasses.replace(cfg, epochs=epochs)
    if max_steps is not None:
        cfg = dataclasses.replace(cfg, max_steps=max_steps)
    pairs = Path(pairs_path) if pairs_path is not None else REPO_ROOT / params.paths.pairs
    if not pairs.exists():
        raise FileNotFoundError(f"{pairs}: frame-pair cache not found (run `corract data pairs`)")
    default_out = REPO_ROOT / params.paths.models_dir / f"{policy_name}.ckpt"
    out_path = Path(out) if out is not None else default_out

    t_start = time.perf_counter()
    L.seed_everything(params.seed, workers=True, verbose=False)
    probe = make_datamodule(params, pairs)
    policy = build_policy(params, policy_name, probe.features, probe.stats)
    prev = tuple(getattr(policy, "prev_cameras", ()))
    dm = probe if prev == () else make_datamodule(params, pairs, prev)
    module = PolicyModule(policy, cfg)
    summary = EpochSummary()
    with torch_flags_restored():
        trainer = make_trainer(cfg, loggers, [summary], progress)
        trainer.fit(module, datamodule=dm)
        has_val = len(getattr(dm, "val_set", None) or ()) > 0
        if has_val and module.val_done_at_step != trainer.global_step:
            # Stopped by max_steps mid-epoch: measure the final weights on the validation split.
            trainer.validate(module, datamodule=dm, verbose=False)
    val_final = module.epoch_means("val") if module.val_done_at_step >= 0 else {}
    train_final = summary.history[-1] if summary.history else {}

    metrics: dict[str, Any] = {
        "policy": policy_name,
        "profile": params.profile,
        "seed": params.seed,
        "epochs": len(summary.history),  # epochs whose end was reached
        "steps": trainer.global_step,
        "params": count_parameters(policy),
        "samples_per_s": summary.train_samples / max(summary.train_seconds, 1e-9),
        "train_samples": summary.train_samples,
        "wall_s": time.perf_counter() - t_start,
    }
    metrics.update({k: v for k, v in train_final.items() if k.startswith("train_")})
    metrics.update({f"val_{k}": v for k, v in val_final.items()})
    policy.eval()
    written: Path | None = None
    if trainer.is_global_zero:
        save_policy(policy, out_path, extra={"metrics": metrics, **(extra or {})})
        write_json_atomic(out_path.with_suffix(".json"), metrics)
        written = out_path
    return FitResult(policy=policy, checkpoint=written, metrics=metrics, history=summary.history)
