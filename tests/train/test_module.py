"""PolicyModule wiring, with a small real policy double (no data cache, no MLflow): fast.

The double implements the policy contract (`compute_loss`, `param_groups`, `on_train_step_end`)
so these tests pin the module's own behaviour: the optimizer's learning rates, gradient clipping,
the EMA hook, logged metric names and the per-epoch summary line. The real policies are trained
in test_fit.py.
"""

from __future__ import annotations

import math
import re
import sys

import lightning as L
import pytest
import torch
from lightning.pytorch.callbacks import TQDMProgressBar
from torch import nn
from torch.utils.data import DataLoader, Dataset

from corract.callbacks import EpochSummary, summary_line
from corract.config import RecipeConfig, TrainConfig
from corract.train import PolicyModule, lr_factor, make_trainer

D, K, H, W = 7, 4, 16, 16


class _Pairs(Dataset):
    """Random frames with a learnable action: action = mean image intensity + qpos."""

    def __init__(self, n: int, seed: int) -> None:
        g = torch.Generator().manual_seed(seed)
        self.img = torch.randint(0, 256, (n, 3, H, W), generator=g, dtype=torch.uint8)
        self.qpos = torch.randn(n, D, generator=g)

    def __len__(self) -> int:
        return len(self.qpos)

    def __getitem__(self, i: int) -> dict:
        target = self.qpos[i] + self.img[i].float().mean() / 255.0
        return {
            "qpos": self.qpos[i],
            "images": {"cam": self.img[i]},
            "action": target.expand(K, D).clone(),
            "action_is_pad": torch.zeros(K, dtype=torch.bool),
        }


class _Data(L.LightningDataModule):
    def __init__(self) -> None:
        super().__init__()
        self.train, self.val = _Pairs(24, 0), _Pairs(8, 1)

    def train_dataloader(self) -> DataLoader:
        return DataLoader(self.train, batch_size=8, shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return DataLoader(self.val, batch_size=8)


class _DoublePolicy(nn.Module):
    """A tiny conv 'backbone' plus a linear head; loss = l1 + 0.1 * kl (a weight penalty)."""

    def __init__(self) -> None:
        super().__init__()
        self.backbone = nn.Sequential(nn.Conv2d(3, 4, 3, stride=2), nn.AdaptiveAvgPool2d(1))
        self.head = nn.Linear(4 + D, K * D)
        self.steps_ended = 0

    def compute_loss(self, batch: dict) -> dict:
        feat = self.backbone(batch["images"]["cam"].float() / 255.0).flatten(1)  # (B, 4)
        pred = self.head(torch.cat([feat, batch["qpos"]], 1)).view(-1, K, D)  # (B, K, D)
        l1 = (pred - batch["action"]).abs().mean()
        kl = sum((p**2).sum() for p in self.head.parameters()) * 1e-3
        return {"loss": l1 + 0.1 * kl, "l1": l1, "kl": kl}

    def param_groups(self, lr: float, lr_backbone: float, weight_decay: float) -> list[dict]:
        return [
            {"params": list(self.head.parameters()), "lr": lr},
            {"params": list(self.backbone.parameters()), "lr": lr_backbone},
        ]

    def on_train_step_end(self) -> None:
        self.steps_ended += 1


FAST = RecipeConfig(lr=1e-2)


def _train(
    cfg: TrainConfig, seed: int = 0, recipe: RecipeConfig = FAST, callbacks: tuple = ()
) -> tuple[PolicyModule, EpochSummary, L.Trainer]:
    L.seed_everything(seed, verbose=False)
    module = PolicyModule(_DoublePolicy(), cfg, recipe)
    summary = EpochSummary()
    trainer = make_trainer(cfg, None, [summary, *callbacks], progress=True)
    trainer.fit(module, datamodule=_Data())
    return module, summary, trainer


def test_optimizer_uses_policy_groups_with_backbone_lr() -> None:
    recipe = RecipeConfig(lr=3e-3, lr_backbone=1e-4, weight_decay=0.05, betas=(0.95, 0.99))
    module = PolicyModule(_DoublePolicy(), TrainConfig(), recipe)
    opt = module.configure_optimizers()["optimizer"]
    assert isinstance(opt, torch.optim.AdamW)
    assert [g["lr"] for g in opt.param_groups] == [3e-3, 1e-4]
    assert all(g["weight_decay"] == 0.05 for g in opt.param_groups)
    assert all(g["betas"] == (0.95, 0.99) and g["eps"] == 1e-8 for g in opt.param_groups)


class _RecordLR(L.Callback):
    """The rate of every group at each optimizer step (before it)."""

    def __init__(self) -> None:
        self.lrs: list[list[float]] = []

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        self.lrs.append([g["lr"] for g in trainer.optimizers[0].param_groups])


@pytest.mark.parametrize("scheduler", ["cosine", "constant"])
def test_schedule_warms_up_then_follows_the_recipe(scheduler: str) -> None:
    """2 warm-up steps from 0, then a half cosine to 0 at the run's last step (or constant),
    per step, on every group's own rate."""
    recipe = RecipeConfig(lr=1e-2, lr_backbone=1e-3, scheduler=scheduler, warmup_steps=2)
    record = _RecordLR()
    cfg = TrainConfig(epochs=3, sanity_val_steps=0)  # 3 steps an epoch: 9 steps
    _train(cfg, recipe=recipe, callbacks=(record,))
    assert len(record.lrs) == 9
    want = [0.0, 0.5] + [
        0.5 * (1 + math.cos(math.pi * (s - 2) / 7)) if scheduler == "cosine" else 1.0
        for s in range(2, 9)
    ]
    for got, w in zip(record.lrs, want, strict=True):
        assert got == pytest.approx([1e-2 * w, 1e-3 * w], abs=1e-12)
    assert [lr_factor(recipe, 9)(s) for s in range(9)] == pytest.approx(want)
    if scheduler == "cosine":
        assert lr_factor(recipe, 9)(9) == pytest.approx(0.0, abs=1e-12)
        assert lr_factor(recipe, 9)(20) == 0.0  # past the plan: stays at 0


def test_fit_logs_components_summary_line_and_ema_hook(capsys: pytest.CaptureFixture) -> None:
    cfg = TrainConfig(epochs=2, sanity_val_steps=0, log_every_n_steps=1)
    module, summary, trainer = _train(cfg)
    assert trainer.global_step == 6  # 24 samples / 8 per batch x 2 epochs
    assert module.policy.steps_ended == 6  # the EMA hook ran after every optimizer step
    for key in ("train/loss_epoch", "train/l1_epoch", "train/kl_epoch", "val/loss", "val/l1"):
        assert torch.isfinite(trainer.callback_metrics[key]), key
    assert trainer.callback_metrics["train/samples_per_s"] > 0
    assert [row["epoch"] for row in summary.history] == [1, 2]
    assert summary.train_samples == 48
    # the epoch mean of the module equals Lightning's own epoch reduction
    last = summary.history[-1]
    assert last["train_loss"] == pytest.approx(float(trainer.callback_metrics["train/loss_epoch"]))
    assert last["val_loss"] == pytest.approx(float(trainer.callback_metrics["val/loss"]))
    out = capsys.readouterr().out
    pattern = r"epoch 2/2 train_loss \S+ val_loss \S+ l1 \S+ kl \S+ [\d.]+ samples/s"
    assert re.search(pattern, out), out


class _RecordClipped(PolicyModule):
    """Records the gradient norm right after Lightning applied `gradient_clip_val`."""

    norms: list[float]

    def configure_gradient_clipping(
        self, optimizer, gradient_clip_val=None, gradient_clip_algorithm=None
    ):
        super().configure_gradient_clipping(optimizer, gradient_clip_val, gradient_clip_algorithm)
        grads = [p.grad.norm() for p in self.parameters() if p.grad is not None]
        self.norms.append(float(torch.linalg.vector_norm(torch.stack(grads))))


def test_gradient_clipping_uses_grad_clip() -> None:
    cfg = TrainConfig(epochs=1, sanity_val_steps=0, max_steps=2)
    L.seed_everything(0, verbose=False)
    module = _RecordClipped(_DoublePolicy(), cfg, RecipeConfig(grad_clip=1e-3))
    module.norms = []
    make_trainer(cfg, None, [], progress=False, grad_clip=1e-3).fit(module, datamodule=_Data())
    assert len(module.norms) == 2
    assert all(n <= 1e-3 * (1 + 1e-4) for n in module.norms)


def test_progress_bar_draws_in_a_log_file(monkeypatch: pytest.MonkeyPatch) -> None:
    """stdout a file or pipe (a DVC stage): a tqdm bar that writes as it goes; a tty: default."""
    cfg = TrainConfig(epochs=1)
    monkeypatch.setattr(sys.stdout, "isatty", lambda: False)
    bar = make_trainer(cfg, None, [], progress=True).progress_bar_callback
    assert type(bar) is TQDMProgressBar and bar.refresh_rate == 20
    monkeypatch.setattr(sys.stdout, "isatty", lambda: True)
    assert type(make_trainer(cfg, None, [], progress=True).progress_bar_callback) is not (
        TQDMProgressBar
    )
    assert make_trainer(cfg, None, [], progress=False).progress_bar_callback is None


def test_summary_line_format() -> None:
    row = {"epoch": 3, "train_loss": 0.123, "val_loss": 0.145, "train_l1": 0.1, "train_kl": 0.002}
    row["samples_per_s"] = 12.34
    assert summary_line(row, 20) == (
        "epoch 3/20 train_loss 0.123 val_loss 0.145 l1 0.1 kl 0.002 12.3 samples/s"
    )
    # no validation ran (e.g. val_fraction 0): no val_loss field
    assert summary_line({"epoch": 1, "train_loss": 1.0, "samples_per_s": 1.0}, 1) == (
        "epoch 1/1 train_loss 1 1.0 samples/s"
    )


def test_seeded_module_runs_are_reproducible() -> None:
    cfg = TrainConfig(epochs=1, sanity_val_steps=0)
    a = _train(cfg, seed=5)[1].history[-1]
    b = _train(cfg, seed=5)[1].history[-1]
    c = _train(cfg, seed=6)[1].history[-1]
    assert a["train_loss"] == b["train_loss"] and a["val_loss"] == b["val_loss"]
    assert a["train_loss"] != c["train_loss"]


@pytest.mark.parametrize("profile", ["cpu", "paper"])
@pytest.mark.parametrize("name", ["act", "corract", "dp"])
def test_each_policy_optimizer_follows_its_recipe(name: str, profile: str, monkeypatch) -> None:
    """The real policies (smoke sizes) with the recipes params give them: the rate of each group,
    betas, eps, weight decay and the schedule."""
    from types import SimpleNamespace

    from corract.compose import compose_params
    from corract.policies import PolicyFeatures, make_policy

    params, smoke = compose_params(profile), compose_params("smoke")
    recipe = params.train.recipe_for(name)
    f = PolicyFeatures(
        cameras=smoke.sim.cameras,
        image_height=48,
        image_width=64,
        state_dim=7,
        action_dim=7,
        chunk_size=smoke.data.chunk_size,
        correlation_camera=smoke.data.correlation_camera,
        fps=10.0,
    )
    policy = make_policy(name, smoke.policy_config(name), f, None)
    module = PolicyModule(policy, params.train, recipe)
    monkeypatch.setattr(PolicyModule, "trainer", SimpleNamespace(estimated_stepping_batches=3000))
    conf = module.configure_optimizers()
    opt, sched = conf["optimizer"], conf["lr_scheduler"]["scheduler"]
    assert conf["lr_scheduler"]["interval"] == "step"
    assert {g["name"]: g["lr"] for g in opt.param_groups} == pytest.approx(
        {"main": recipe.lr * lr_factor(recipe, 3000)(0), "backbone": 0.0}
        if recipe.warmup_steps
        else {"main": recipe.lr, "backbone": recipe.backbone_lr}
    )
    assert {g["name"]: g["initial_lr"] for g in opt.param_groups} == {
        "main": recipe.lr,
        "backbone": recipe.backbone_lr,
    }
    for g in opt.param_groups:
        assert g["betas"] == tuple(recipe.betas) and g["eps"] == recipe.eps
        assert g["weight_decay"] == recipe.weight_decay
    for _ in range(600):
        opt.step()
        sched.step()
    factor = lr_factor(recipe, 3000)(600)
    assert [g["lr"] for g in opt.param_groups] == pytest.approx(
        [g["initial_lr"] * factor for g in opt.param_groups]
    )
    if name == "dp":  # diffusion_policy: 1e-4 on all weights, cosine after 500 warm-up steps
        assert (recipe.lr, recipe.backbone_lr, recipe.betas) == (1e-4, 1e-4, (0.95, 0.999))
        assert (recipe.weight_decay, recipe.scheduler) == (1e-6, "cosine")
        assert recipe.warmup_steps == (500 if profile == "paper" else 100)  # cpu.yaml
        assert 0 < factor < 1
    elif profile == "paper":  # ACT's own recipe
        assert (recipe.lr, recipe.backbone_lr, recipe.weight_decay) == (1e-5, 1e-5, 1e-4)
        assert recipe.scheduler == "constant" and factor == 1.0
    else:  # the cpu profile's departures (conf/profile/cpu.yaml): 1e-4, clip 10
        assert (recipe.lr, recipe.backbone_lr, recipe.grad_clip) == (1e-4, 1e-4, 10.0)


def test_epoch_means_of_bf16_entries_do_not_stall() -> None:
    """A loss entry in bf16 (bf16-mixed) is summed in float32: 1,000 steps of an accuracy of 1.0
    at batch 32 mean 1.0 (summed in bf16 the sum stops growing and the mean reads far below 1)."""

    class _Bf16(_DoublePolicy):
        def compute_loss(self, batch: dict) -> dict:
            return {"loss": torch.zeros(()), "acc": torch.ones((), dtype=torch.bfloat16)}

    module = PolicyModule(_Bf16(), TrainConfig(epochs=1), FAST)
    batch = {"qpos": torch.zeros(32, D)}
    for _ in range(1000):
        module._step(batch, "train")
    assert module.epoch_means("train")["acc"] == pytest.approx(1.0)
