"""Inter-frame correlation ACT configuration: ACT's sizes plus the correlation network's."""

from __future__ import annotations

from dataclasses import dataclass

from corract.policies.act.config import ACTConfig


@dataclass(frozen=True)
class CorrACTConfig(ACTConfig):
    """ACT plus the paper's inter-frame correlation network (Sec. III-A).

    The cost-map CNN is derived from the feature-map size (see corract/nn/correlation.py,
    `cost_cnn_plan`); `cost_cnn_layers` only forces the number of strided convolutions.
    """

    n_cost_latents: int = 2  # learned latent queries of the cross-attention (paper: 2)
    n_cost_blocks: int = 3  # spatial self-attention blocks (paper: 3)
    cost_scale: bool = True  # divide the dot products by sqrt(D), as RAFT does
    cost_cnn_layers: int | None = None  # None: derived (3 at the paper's 15x20 features)
    cost_kernel: int = 6  # paper: 6x6 stride-2 convolutions

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.n_cost_latents < 1 or self.n_cost_blocks < 0:
            raise ValueError("n_cost_latents must be >= 1 and n_cost_blocks >= 0")
        if self.cost_cnn_layers is not None and not 1 <= self.cost_cnn_layers <= 5:
            raise ValueError("cost_cnn_layers must be null or in 1..5")
        if self.cost_kernel < 2:
            raise ValueError("cost_kernel must be at least 2")
        if self.d_model % 4:
            raise ValueError("d_model must be a multiple of 4 (cost CNN widths d/4, d/2, d)")
