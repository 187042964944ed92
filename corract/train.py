"""One LightningModule serving every policy, and `fit`, the function behind `corract train run`.

The module knows nothing about a particular policy: it calls `policy.compute_loss(batch)` (a dict
with `loss` and its components, e.g. `l1`, `kl` or `mse`), builds AdamW from
`policy.param_groups(lr, lr_backbone, weight_decay)` (the backbone gets its own learning rate) with
the policy's recipe (`train.recipe.<policy>`: betas, eps, a constant or cosine schedule per step
after a linear warm-up, gradient clipping) and calls `policy.on_train_step_end()` after every
optimizer step (Diffusion Policy updates its EMA there). Normalisation lives in the policy (it
receives the cache's `stats`), so batches reach it raw: uint8 images, qpos and actions in joint
units.

Seeding: `lightning.seed_everything(params.train_seed, workers=True)` (`train.seed`, or `seed`
when null) before the policy is built, with no per-policy offset; the train/val split follows
`seed` (the data's) and the batch order `train_seed`. Every policy therefore sees the same split
and the same shuffling order, so differences between policies come from the models, not from the
data they happened to draw; a sweep over `train.seed` retrains on the same split. Same seed, same
data and CPU -> the same weights and losses, bit for bit (see tests/train).

Multi-GPU: `train.accelerator`, `train.devices` and `train.strategy` come from params.yaml. For
DDP set `strategy: ddp` and `devices: N` and launch the command under torchrun, e.g.
`torchrun --nproc_per_node 4 -m pipeline.cli train run --policy corract --profile paper`;
Lightning picks up the torchrun environment. Batch size is per process, the checkpoint, metrics
file and MLflow artifacts are written by rank zero only, and the epoch summary line shows rank
zero's own averages (the logged epoch metrics are synchronised across ranks).

Resuming: Lightning's ModelCheckpoint keeps `last.ckpt`, the newest state only (weights,
optimizer, scheduler, loops, the epoch summaries), in `<out stem>.lightning/` beside the policy
file (`models/<policy>.lightning/`, a persistent DVC output), at every epoch end or every
`train.checkpoint_every_n_steps` steps, and at the end of the run. `fit` resumes from it
(`trainer.fit(ckpt_path=...)`) when its hyperparameters (the resume key: policy, its config and
recipe, seed, batch size, data) and parameter shapes match this run's; otherwise it starts fresh
and says why. The planned length (epochs, max_steps) is not part of the key: a finished run
resumed with more epochs trains on; one already past a shorter plan is not resumed (it would
export the longer run's weights as the shorter plan's).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import lightning as L
import torch
from lightning.pytorch.callbacks import (
    Callback,
    LearningRateMonitor,
    ModelCheckpoint,
    TQDMProgressBar,
)
from lightning.pytorch.utilities.rank_zero import rank_zero_only
from torch import nn

from corract.callbacks import ClosedLoopEval, EpochSummary
from corract.config import Params, RecipeConfig, TrainConfig
from corract.data.atomic import write_json
from corract.host import StealMeter
from corract.resume import RUN_ID_KEY, ResumePoint, checkpoint_dir, resume_check, resume_key


class PolicyModule(L.LightningModule):
    """Wraps any registered policy for Lightning: loss logging, AdamW, EMA hook.

    Args:
        policy: a policy `nn.Module` with `compute_loss(batch) -> dict` (key `loss` plus its
            components), `param_groups(lr, lr_backbone, weight_decay) -> list[dict]` and
            `on_train_step_end()`.
        train_cfg: trainer settings.
        recipe: the policy's optimisation recipe (default: `RecipeConfig()`).
        hparams: plain values (JSON-like) saved in every Lightning checkpoint
            (`save_hyperparameters`); `fit` stores the resume key there.
    """

    def __init__(
        self,
        policy: nn.Module,
        train_cfg: TrainConfig,
        recipe: RecipeConfig | None = None,
        hparams: dict[str, Any] | None = None,
    ) -> None:
        super().__init__()
        self.policy = policy
        self.train_cfg = train_cfg
        self.recipe = recipe or RecipeConfig()
        if hparams:
            # logger=False: pipeline.tracking logs the flattened params itself (MLflow refuses
            # a param logged twice with another value)
            self.save_hyperparameters(hparams, logger=False)
        # Sample-weighted sums of each loss entry over the current epoch, per stage; read by
        # EpochSummary. Kept here (not from trainer.callback_metrics) because Lightning reduces
        # the epoch metrics only after the epoch-end hooks have run.
        self.epoch_sums: dict[str, dict[str, torch.Tensor]] = {"train": {}, "val": {}}
        self.epoch_counts: dict[str, int] = {"train": 0, "val": 0}
        self.val_done_at_step = -1  # global step at which the last full validation ended
        self.tracking_run_id: str | None = None  # kept in Lightning checkpoints (see fit)

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        if self.tracking_run_id:
            checkpoint[RUN_ID_KEY] = self.tracking_run_id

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
            # in float32 on the device (no sync per step): a bf16 entry summed in bf16 stops
            # growing once the sum's spacing exceeds what a step adds (an epoch's mean of a
            # bf16 accuracy of 1.0 read 0.59 after 430 steps)
            sums[k] = sums.get(k, 0.0) + v.float() * batch_size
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

    def configure_optimizers(self) -> dict[str, Any]:
        r = self.recipe
        groups = self.policy.param_groups(r.lr, r.backbone_lr, r.weight_decay)
        opt = torch.optim.AdamW(
            groups, lr=r.lr, betas=tuple(r.betas), eps=r.eps, weight_decay=r.weight_decay
        )
        total = int(self.trainer.estimated_stepping_batches) if r.scheduler == "cosine" else 0
        # A plain function, not a callable object: LambdaLR then leaves it out of its state, so
        # a resumed run rebuilds it with its own total (a longer plan stretches the cosine).
        factor = lr_factor(r, total)
        sched = torch.optim.lr_scheduler.LambdaLR(opt, factor)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}


def lr_factor(recipe: RecipeConfig, total_steps: int) -> Any:
    """step -> the factor on each group's rate: a linear warm-up from 0 over warmup_steps, then 1
    (constant) or a half cosine to 0 at `total_steps` (diffusers' get_scheduler, as
    diffusion_policy uses it)."""
    warmup, kind = recipe.warmup_steps, recipe.scheduler

    def factor(step: int) -> float:
        if step < warmup:
            return step / warmup
        if kind == "constant":
            return 1.0
        progress = (step - warmup) / max(1, total_steps - warmup)
        return max(0.0, 0.5 * (1.0 + math.cos(math.pi * min(progress, 1.0))))

    return factor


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


def make_datamodule(
    params: Params,
    pairs_path: Path,
    prev_cameras: tuple[str, ...] = (),
    grip_onset: float | None = None,
    hold_label: tuple[tuple[int, ...], float] | None = None,
) -> Any:
    """The frame-pair data module configured from params (data and train sections); the
    policy's previous-frame cameras, grip clock onset and hold label (`corract.data.grip`) where
    it has them."""
    from corract.data.dataset import PairsDataModule

    d = params.data
    return PairsDataModule(
        pairs_path,
        batch_size=params.train.batch_size,
        val_fraction=d.val_fraction,
        seed=params.seed,
        shuffle_seed=params.train_seed,
        num_workers=d.loader_workers,
        prev_cameras=tuple(prev_cameras),
        in_memory=d.in_memory,
        in_memory_max_gb=d.in_memory_max_gb,
        end_padding=params.train.end_padding,
        grip_onset=grip_onset,
        hold_label=hold_label,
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
    cfg: TrainConfig,
    loggers: list | None,
    callbacks: list[Callback],
    progress: bool,
    grad_clip: float = 0.0,
) -> L.Trainer:
    """The Lightning trainer of `cfg`; `grad_clip` (the recipe's max norm, 0: off). Lightning
    checkpointing is on when `callbacks` holds a ModelCheckpoint (see `fit`)."""
    if progress and not sys.stdout.isatty():
        # Lightning's default (rich) bar draws only when the epoch ends if stdout is a file or a
        # pipe (a DVC stage, nohup): a tqdm bar refreshed every 20 batches shows progress there.
        callbacks = [*callbacks, TQDMProgressBar(refresh_rate=20)]
    return L.Trainer(
        max_epochs=cfg.epochs,
        max_steps=cfg.max_steps,
        accelerator=cfg.accelerator,
        devices=cfg.devices,
        num_nodes=cfg.num_nodes,
        strategy=cfg.strategy,
        precision=cfg.resolved_precision(),
        gradient_clip_val=grad_clip if grad_clip > 0 else None,
        limit_val_batches=cfg.limit_val_batches,
        log_every_n_steps=cfg.log_every_n_steps,
        # "warn": deterministic kernels where they exist; ops without one warn instead of failing.
        deterministic="warn" if cfg.deterministic else False,
        logger=loggers or False,
        callbacks=callbacks,
        # the policy file is written by `fit` (save_policy); Lightning's own checkpoints (for
        # resuming) only where a ModelCheckpoint is given
        enable_checkpointing=any(isinstance(c, ModelCheckpoint) for c in callbacks),
        enable_progress_bar=progress,
        enable_model_summary=progress,
        num_sanity_val_steps=cfg.sanity_val_steps,
    )


@rank_zero_only
def _say(message: str) -> None:
    print(message, flush=True)


def fit(
    params: Params,
    policy_name: str,
    pairs_path: str | os.PathLike | None = None,
    out: str | os.PathLike | None = None,
    *,
    epochs: int | None = None,
    max_steps: int | None = None,
    loggers: list | Callable[[str | None], list] | None = None,
    progress: bool = True,
    extra: dict[str, Any] | None = None,
    callbacks: list[Callback] | None = None,
) -> FitResult:
    """Train one policy on the frame-pair cache and write its checkpoint and metrics file.

    Resumes from `last.ckpt` in `checkpoint_dir(out)` when it was made with the same resume key
    (see `resume_key`) and `train.resume` is on; else trains from scratch and says why.

    Args:
        params: resolved parameters (profile applied).
        policy_name: a registered policy name.
        pairs_path: the frame-pair cache (default: params.paths.pairs).
        out: checkpoint path (default: <models_dir>/<policy>.ckpt); the metrics JSON goes beside
            it with the suffix `.json`, Lightning's checkpoints in `<stem>.lightning/`.
        epochs, max_steps: override params.train.
        loggers: Lightning loggers, or a function that makes them once the resume is decided:
            it gets the MLflow run id kept in the checkpoint being resumed (None when training
            from scratch), so a resumed run logs on to its own run (pipeline.commands.train).
            The first logger with a `run_id` (MLFlowLogger) is kept in the checkpoints.
        progress: show Lightning's progress bar and model summary.
        extra: stored in the checkpoint next to the weights (e.g. git commit, run id).
        callbacks: further Lightning callbacks.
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
    recipe = cfg.recipe_for(policy_name)
    pairs = Path(pairs_path) if pairs_path is not None else Path(params.paths.pairs)
    if not pairs.exists():
        raise FileNotFoundError(f"{pairs}: frame-pair cache not found (run `corract data pairs`)")
    default_out = Path(params.paths.models_dir) / f"{policy_name}.ckpt"
    out_path = Path(out) if out is not None else default_out

    t_start = time.perf_counter()
    steal = StealMeter()
    L.seed_everything(params.train_seed, workers=True, verbose=False)
    from corract.data.pairs import check_cache_settings

    check_cache_settings(pairs, params.data)
    probe = make_datamodule(params, pairs)
    policy = build_policy(params, policy_name, probe.features, probe.stats)
    prev = tuple(getattr(policy, "prev_cameras", ()))
    onset = getattr(policy, "grip_onset", None)
    hold = getattr(policy, "hold_label", None)
    plain = prev == () and onset is None and hold is None
    dm = probe if plain else make_datamodule(params, pairs, prev, onset, hold)
    key = resume_key(params, policy_name, recipe, probe.features, probe.stats, pairs)
    hparams = {"resume_key": key, "profile": params.profile}
    hparams.update(epochs=cfg.epochs, max_steps=cfg.max_steps)
    module = PolicyModule(policy, cfg, recipe, hparams)

    ckpt_dir = checkpoint_dir(out_path)
    last = ckpt_dir / "last.ckpt"
    resume_from: Path | None = None
    resumed_step = 0
    point = ResumePoint(None)
    if last.exists():
        point = (
            resume_check(last, key, module, cfg.epochs, cfg.max_steps)
            if cfg.resume
            else ResumePoint(None, "train.resume: false")
        )
        if point.step is None:
            _say(f"{policy_name}: not resuming from {last}: {point.why}; training from scratch")
        else:
            resume_from, resumed_step = last, point.step
            _say(f"{policy_name}: resuming from {last} at step {point.step}")
    if callable(loggers):
        loggers = loggers(point.run_id if resume_from is not None else None)
    module.tracking_run_id = next(
        (lg.run_id for lg in loggers or () if isinstance(getattr(lg, "run_id", None), str)), None
    )
    summary = EpochSummary()
    every = cfg.checkpoint_every_n_steps
    # The newest state only, as `last.ckpt`: the "top 1" without a monitor is the latest save.
    # (save_last=True writes last.ckpt at an epoch end only beside a top-k file, i.e. every
    # checkpoint twice; with save_top_k=0 it skips epoch ends altogether.)
    checkpoint = ModelCheckpoint(
        dirpath=ckpt_dir,
        filename=last.stem,
        save_top_k=1,
        every_n_train_steps=every or None,  # None (and no other trigger): every epoch end
        enable_version_counter=False,  # overwrite the last.ckpt of a run not resumed
    )
    all_callbacks: list[Callback] = [summary, checkpoint, *(callbacks or [])]
    closed_loop = None
    if cfg.eval_every_epochs > 0:
        from corract.evaluate import bench_mismatch

        why = bench_mismatch(policy.features, params.sim)
        if why is None:
            closed_loop = ClosedLoopEval(
                params, cfg.eval_every_epochs, cfg.eval_episodes, cfg.eval_scenario
            )
            all_callbacks.append(closed_loop)
        else:  # e.g. a real robot's store: its cameras and joints are not the bench's
            _say(f"{policy_name}: no closed-loop evaluation during training: {why}")
    if loggers:  # LearningRateMonitor refuses a trainer without a logger
        all_callbacks.append(LearningRateMonitor(logging_interval="step"))
    with torch_flags_restored():
        trainer = make_trainer(cfg, loggers, all_callbacks, progress, recipe.grad_clip)
        trainer.fit(module, datamodule=dm, ckpt_path=resume_from, weights_only=True)
        # The finished state too (a step trigger need not fall on the last step): a rerun with
        # the same plan resumes at its end and only exports, a longer plan trains on.
        trainer.save_checkpoint(last, weights_only=False)
        has_val = len(getattr(dm, "val_set", None) or ()) > 0
        if has_val and module.val_done_at_step != trainer.global_step:
            # Stopped by max_steps mid-epoch: measure the final weights on the validation split.
            trainer.validate(module, datamodule=dm, verbose=False)
    val_final = module.epoch_means("val") if module.val_done_at_step >= 0 else {}
    train_final = summary.history[-1] if summary.history else {}

    metrics: dict[str, Any] = {
        "policy": policy_name,
        "profile": params.profile,
        "seed": params.train_seed,
        "data_seed": params.seed,
        "epochs": len(summary.history),  # epochs whose end was reached
        "steps": trainer.global_step,
        "resumed_from_step": resumed_step,  # 0: trained from scratch
        "params": count_parameters(policy),
        "samples_per_s": summary.train_samples / max(summary.train_seconds, 1e-9),
        "train_samples": summary.train_samples,
        "wall_s": time.perf_counter() - t_start,  # this process's share of a resumed run
        # the hypervisor's share of the CPU meanwhile (None off Linux): what samples/s lost to it
        "cpu_steal": steal.fraction(),
    }
    metrics.update({k: v for k, v in train_final.items() if k.startswith("train_")})
    metrics.update({f"val_{k}": v for k, v in val_final.items()})
    if closed_loop is not None and closed_loop.history:
        metrics["eval_success"] = closed_loop.history[-1][1]  # this process's last evaluation
    policy.eval()
    written: Path | None = None
    if trainer.is_global_zero:
        save_policy(policy, out_path, extra={"metrics": metrics, **(extra or {})})
        write_json(out_path.with_suffix(".json"), metrics, sort_keys=True)
        written = out_path
    return FitResult(policy=policy, checkpoint=written, metrics=metrics, history=summary.history)
