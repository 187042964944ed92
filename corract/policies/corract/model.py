"""Inter-frame correlation ACT policy (being written)."""

from __future__ import annotations

from torch import nn

from corract.policies.corract.config import CorrACTConfig
from corract.policies.registry import register_policy


@register_policy("corract", CorrACTConfig)
class CorrACTPolicy(nn.Module):
    name = "corract"
