"""ResNet-18 with torchvision's state-dict layout, so a torchvision weights file loads into it.

torchvision cannot be installed here (its wheel needs another torch), so the network is written
out; `ResNet18().state_dict()` has exactly torchvision's `resnet18()` keys and shapes (checked by
tests/nn/test_resnet.py against a hard-coded list). `ResNetBackbone` is the feature trunk used by
the policies: no avgpool/fc, optionally truncated after layer3, optionally with GroupNorm in place
of BatchNorm (diffusion_policy replaces BatchNorm with GroupNorm(C // 16) in its image encoders).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

import torch
from torch import Tensor, nn

from corract.torchio import load_weights_only

Norm = Literal["batch", "group"]
STAGE_CHANNELS = (64, 128, 256, 512)


def _norm(channels: int, norm: Norm) -> nn.Module:
    if norm == "batch":
        return nn.BatchNorm2d(channels)
    # diffusion_policy: GroupNorm with 16 channels per group
    return nn.GroupNorm(num_groups=max(1, channels // 16), num_channels=channels)


class BasicBlock(nn.Module):
    """torchvision's BasicBlock (two 3x3 convolutions, identity or 1x1 downsample shortcut)."""

    def __init__(self, in_ch: int, out_ch: int, stride: int, norm: Norm) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(in_ch, out_ch, 3, stride, 1, bias=False)
        self.bn1 = _norm(out_ch, norm)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(out_ch, out_ch, 3, 1, 1, bias=False)
        self.bn2 = _norm(out_ch, norm)
        self.downsample: nn.Module | None = None
        if stride != 1 or in_ch != out_ch:
            self.downsample = nn.Sequential(
                nn.Conv2d(in_ch, out_ch, 1, stride, bias=False), _norm(out_ch, norm)
            )

    def forward(self, x: Tensor) -> Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


def _stage(in_ch: int, out_ch: int, stride: int, norm: Norm) -> nn.Sequential:
    return nn.Sequential(
        BasicBlock(in_ch, out_ch, stride, norm), BasicBlock(out_ch, out_ch, 1, norm)
    )


def _init(module: nn.Module) -> None:
    # torchvision's initialisation: Kaiming-normal convolutions, unit-scale norms
    for m in module.modules():
        if isinstance(m, nn.Conv2d):
            nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
        elif isinstance(m, nn.BatchNorm2d | nn.GroupNorm):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)


class ResNetBackbone(nn.Module):
    """ResNet-18 feature trunk: (B, 3, H, W) -> (B, C, H/s, W/s).

    Args:
        layers: 4 for the full trunk (s = 32, C = 512), 3 to stop after layer3 (s = 16, C = 256).
        norm: "batch" (torchvision) or "group" (diffusion_policy).
        weights: optional path to a torchvision resnet18 state_dict (`load_torchvision_weights`).
    """

    def __init__(self, layers: int = 4, norm: Norm = "batch", weights: str | None = None) -> None:
        super().__init__()
        if layers not in (3, 4):
            raise ValueError(f"ResNetBackbone: layers must be 3 or 4, got {layers}")
        self.conv1 = nn.Conv2d(3, 64, 7, 2, 3, bias=False)
        self.bn1 = _norm(64, norm)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        self.layer1 = _stage(64, 64, 1, norm)
        self.layer2 = _stage(64, 128, 2, norm)
        self.layer3 = _stage(128, 256, 2, norm)
        self.layer4 = _stage(256, 512, 2, norm) if layers == 4 else None
        self.num_channels = STAGE_CHANNELS[layers - 1]
        self.stride = 2 ** (layers + 1)
        _init(self)
        if weights:
            load_torchvision_weights(self, weights)
        # channels-last weights and activations: oneDNN's fast convolution path on the CPU (about
        # 25% less time at batch 1 here) and tensor-core friendly on a GPU; values are unchanged
        self.to(memory_format=torch.channels_last)

    def forward(self, x: Tensor) -> Tensor:
        x = x.contiguous(memory_format=torch.channels_last)
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        x = self.layer3(self.layer2(self.layer1(x)))
        return x if self.layer4 is None else self.layer4(x)  # (B, C, H/s, W/s)

    def output_hw(self, height: int, width: int) -> tuple[int, int]:
        """Feature-map size for an input of `height` x `width` (each stride-2 op: ceil(n / 2))."""
        h, w = height, width
        for _ in range(self.stride.bit_length() - 1):
            h, w = (h + 1) // 2, (w + 1) // 2
        return h, w


class ResNet18(ResNetBackbone):
    """The full classifier, key-for-key torchvision's `resnet18()` (1000 classes)."""

    def __init__(self, num_classes: int = 1000, norm: Norm = "batch") -> None:
        super().__init__(layers=4, norm=norm)
        self.avgpool = nn.AdaptiveAvgPool2d((1, 1))
        self.fc = nn.Linear(512, num_classes)

    def forward(self, x: Tensor) -> Tensor:
        x = super().forward(x)  # (B, 512, H/32, W/32)
        return self.fc(torch.flatten(self.avgpool(x), 1))  # (B, classes)


def torchvision_resnet18_shapes() -> dict[str, tuple[int, ...]]:
    """Key -> shape of torchvision's resnet18 state_dict (BatchNorm, 1000 classes)."""
    return {k: tuple(v.shape) for k, v in ResNet18().state_dict().items()}


def load_torchvision_weights(model: nn.Module, path: str | os.PathLike) -> None:
    """Load a torchvision resnet18 state_dict file into `model` (ResNet18 or ResNetBackbone).

    The file must hold exactly torchvision's keys and shapes; missing, unexpected or mis-shaped
    keys are listed in the error. Keys the model lacks (fc, layer4 of a truncated trunk) are
    skipped; with GroupNorm only the affine weight/bias of each norm layer are taken.
    """
    path = Path(path)
    sd = load_weights_only(path, "backbone weights file")
    if isinstance(sd, dict) and "state_dict" in sd and isinstance(sd["state_dict"], dict):
        sd = sd["state_dict"]
    if not isinstance(sd, dict) or not all(isinstance(v, Tensor) for v in sd.values()):
        raise ValueError(f"{path}: expected a state_dict (mapping of name -> tensor)")
    expected = torchvision_resnet18_shapes()
    missing = sorted(set(expected) - set(sd))
    unexpected = sorted(set(sd) - set(expected))
    wrong = [
        f"{k}: {tuple(sd[k].shape)} (expected {expected[k]})"
        for k in expected
        if k in sd and tuple(sd[k].shape) != expected[k]
    ]
    if missing or unexpected or wrong:
        parts = []
        if missing:
            parts.append(f"missing keys {missing[:8]}{' ...' if len(missing) > 8 else ''}")
        if unexpected:
            parts.append(f"unexpected keys {unexpected[:8]}{' ...' if len(unexpected) > 8 else ''}")
        if wrong:
            parts.append(f"wrong shapes {wrong[:8]}")
        raise ValueError(f"{path}: not a torchvision resnet18 state_dict: " + "; ".join(parts))
    own = model.state_dict()
    take = {k: v for k, v in sd.items() if k in own and own[k].shape == v.shape}
    model.load_state_dict(take, strict=False)
