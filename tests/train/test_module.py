"""PolicyModule wiring, with a small real policy double (no data cache, no MLflow): fast.

The double implements the policy contract (`compute_loss`, `param_groups`, `on_train_step_end`)
so these tests pin the module's own behaviour: the optimizer's learning rates, gradient clipping,
the EMA hook, logged metric names and the per-epoch summary line. The real policies are trained
in test_fit.py.
"""

from __future__ import annotations

import re
import sys

import lightning as L
import pytest
import torch
from lightning.pytorch.callbacks import TQDMProgressBar
from torch import nn
from torch.utils.data import DataLoader, Dataset

from corract.config import TrainConfig
from corract.train import EpochSummary, PolicyModule, make_trainer, summary_line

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


def _train(cfg: TrainConfig, seed: int = 0) -> tuple[PolicyModule, EpochSummary, L.Trainer]:
    L.seed_everything(seed, verbose=False)
    module = PolicyModule(_DoublePolicy(), cfg)
    summary = EpochSummary()
    trainer = make_trainer(cfg, None, [summary], progress=True)
    trainer.fit(module, datamodule=_Data())
    return module, summary, trainer


def test_optimizer_uses_policy_groups_with_backbone_lr() -> None:
    cfg = TrainConfig(lr=3e-3, lr_backbone=1e-4, weight_decay=0.05)
    module = PolicyModule(_DoublePolicy(), cfg)
    opt = module.configure_optimizers()
    assert isinstance(opt, torch.optim.AdamW)
    assert [g["lr"] for g in opt.param_groups] == [3e-3, 1e-4]
    assert all(g["weight_decay"] == 0.05 for g in opt.param_groups)


def test_fit_logs_components_summary_line_and_ema_hook(capsys: pytest.CaptureFixture) -> None:
    cfg = TrainConfig(epochs=2, lr=1e-2, sanity_val_steps=0, log_every_n_steps=1)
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
    cfg = TrainConfig(epochs=1, grad_clip=1e-3, sanity_val_steps=0, max_steps=2)
    L.seed_everything(0, verbose=False)
    module = _RecordClipped(_DoublePolicy(), cfg)
    module.norms = []
    make_trainer(cfg, None, [], progress=False).fit(module, datamodule=_Data())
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
    cfg = TrainConfig(epochs=1, lr=1e-2, sanity_val_steps=0)
    a = _train(cfg, seed=5)[1].history[-1]
    b = _train(cfg, seed=5)[1].history[-1]
    c = _train(cfg, seed=6)[1].history[-1]
    assert a["train_loss"] == b["train_loss"] and a["val_loss"] == b["val_loss"]
    assert a["train_loss"] != c["train_loss"]
