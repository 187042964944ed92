"""Diffusion Policy (being written)."""

from __future__ import annotations

from torch import nn

from corract.policies.dp.config import DPConfig
from corract.policies.registry import register_policy


@register_policy("dp", DPConfig)
class DiffusionPolicy(nn.Module):
    name = "dp"
