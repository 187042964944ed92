"""ACT policy (being written)."""

from __future__ import annotations

from torch import nn

from corract.policies.act.config import ACTConfig
from corract.policies.registry import register_policy


@register_policy("act", ACTConfig)
class ACTPolicy(nn.Module):
    name = "act"
