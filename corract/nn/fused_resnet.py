"""Inference-only fusion of G same-shaped ResNet backbones into one grouped-convolution network.

ACT and corract run one ResNet-18 per camera. At batch 1 on the CPU, PyTorch sends the small 3x3
convolutions of layer3/layer4 (input numel <= 20480) to its slow native kernel instead of oneDNN,
and three separate trunks cost three times the per-op overhead. Stacking the cameras along the
channel axis and running every convolution with `groups=G` computes exactly the same functions
(group g only ever sees camera g's channels and weights), in one call per layer, on oneDNN (it
takes every grouped convolution). BatchNorm (eval mode: running statistics) is folded into the
convolution weights and a bias, which only reorders float32 arithmetic.

`FusedBackbones.from_backbones` builds the network from the trained trunks; the policies build it
lazily in eval mode and rebuild it when any weight changes (`weights_key`). It holds copies, never
appears in a `state_dict` and is never trained.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from corract.nn.resnet import BasicBlock, ResNetBackbone


def weights_key(modules: Sequence[nn.Module]) -> tuple:
    """Identity of the current weights: storage and in-place version of every tensor.

    Optimiser steps and `load_state_dict` bump `_version`; `.to()` changes the storage.
    """
    return tuple(
        (t.data_ptr(), t._version, t.device, t.dtype)
        for m in modules
        for t in (*m.parameters(), *m.buffers())
    )


def _fold(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> tuple[Tensor, Tensor]:
    """conv (no bias) then eval-mode BatchNorm -> one conv's (weight, bias)."""
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)  # (C_out,)
    w = conv.weight * scale.view(-1, 1, 1, 1)
    b = bn.bias - bn.running_mean * scale
    if conv.bias is not None:
        b = b + conv.bias * scale
    return w, b


class _GroupedConv(nn.Module):
    """G folded conv+BN pairs side by side: (B, G*C_in, H, W) -> (B, G*C_out, H', W')."""

    def __init__(self, pairs: Sequence[tuple[nn.Conv2d, nn.BatchNorm2d]]) -> None:
        super().__init__()
        conv = pairs[0][0]
        folded = [_fold(c, b) for c, b in pairs]
        weight = torch.cat([w for w, _ in folded], dim=0)  # (G*C_out, C_in, k, k)
        self.register_buffer("weight", weight.contiguous(memory_format=torch.channels_last))
        self.register_buffer("bias", torch.cat([b for _, b in folded], dim=0))  # (G*C_out,)
        self.stride, self.padding, self.groups = conv.stride, conv.padding, len(pairs)

    def forward(self, x: Tensor) -> Tensor:
        return F.conv2d(x, self.weight, self.bias, self.stride, self.padding, 1, self.groups)


class _GroupedBlock(nn.Module):
    def __init__(self, blocks: Sequence[BasicBlock]) -> None:
        super().__init__()
        self.conv1 = _GroupedConv([(b.conv1, b.bn1) for b in blocks])
        self.conv2 = _GroupedConv([(b.conv2, b.bn2) for b in blocks])
        self.downsample = (
            None
            if blocks[0].downsample is None
            else _GroupedConv([(b.downsample[0], b.downsample[1]) for b in blocks])
        )

    def forward(self, x: Tensor) -> Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.conv2(torch.relu_(self.conv1(x)))
        return torch.relu_(out + identity)


class FusedBackbones(nn.Module):
    """G BatchNorm ResNet trunks as one grouped network: (B, G*3, H, W) -> (B, G*C, h, w).

    Channel block g of the input is camera g's normalised image; channel block g of the output
    is what `backbones[g]` returns for it (within float32 rounding).
    """

    def __init__(self, backbones: Sequence[ResNetBackbone]) -> None:
        super().__init__()
        first = backbones[0]
        self.groups = len(backbones)
        self.stem = _GroupedConv([(b.conv1, b.bn1) for b in backbones])
        self.maxpool = nn.MaxPool2d(3, 2, 1)  # per channel, so per camera
        names = ["layer1", "layer2", "layer3"] + (["layer4"] if first.layer4 is not None else [])
        self.blocks = nn.Sequential(
            *(
                _GroupedBlock([getattr(b, name)[i] for b in backbones])
                for name in names
                for i in range(len(getattr(first, name)))
            )
        )
        self.num_channels = first.num_channels

    @classmethod
    def supports(cls, backbones: Sequence[nn.Module]) -> bool:
        """True when the trunks can be fused: BatchNorm ResNets of one depth, in eval mode."""
        if not backbones or not all(isinstance(b, ResNetBackbone) for b in backbones):
            return False
        depths = {b.layer4 is None for b in backbones}
        bn = all(
            isinstance(m, nn.BatchNorm2d)
            for b in backbones
            for m in b.modules()
            if isinstance(m, nn.BatchNorm2d | nn.GroupNorm)
        )
        return len(depths) == 1 and bn and not any(b.training for b in backbones)

    @classmethod
    @torch.no_grad()
    def from_backbones(cls, backbones: Sequence[ResNetBackbone]) -> FusedBackbones:
        if not cls.supports(backbones):
            raise ValueError("FusedBackbones: expected eval-mode BatchNorm ResNets of one depth")
        return cls(backbones).eval()

    def forward(self, x: Tensor) -> Tensor:
        x = x.contiguous(memory_format=torch.channels_last)  # (B, G*3, H, W)
        x = self.maxpool(torch.relu_(self.stem(x)))
        return self.blocks(x)  # (B, G*C, h, w)

    def split(self, x: Tensor) -> list[Tensor]:
        """(B, G*C, h, w) -> G tensors (B, C, h, w), one per trunk."""
        return list(x.split(self.num_channels, dim=1))
