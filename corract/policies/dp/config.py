"""Diffusion Policy (CNN, Chi et al. 2023) configuration."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from corract.config import RecipeConfig

# diffusion_policy's recipe (config/train_diffusion_unet_hybrid_workspace.yaml): AdamW lr 1e-4 for
# all weights (the encoder included), betas (0.95, 0.999), eps 1e-8, weight decay 1e-6, cosine
# schedule after 500 linear warm-up steps, no gradient clipping.
DP_RECIPE = RecipeConfig(
    lr=1e-4,
    lr_backbone=None,
    betas=(0.95, 0.999),
    eps=1e-8,
    weight_decay=1e-6,
    scheduler="cosine",
    warmup_steps=500,
)


@dataclass(frozen=True)
class DPConfig:
    """diffusion_policy's CNN image policy defaults; params.yaml shrinks them per profile."""

    horizon: int = 16  # actions predicted per call, starting at t (must be <= the chunk size k)
    n_obs_steps: int = 2  # observations t-gap and t (1: only t)
    n_action_steps: int = 8  # actions executed of each predicted horizon
    down_dims: list[int] = field(default_factory=lambda: [512, 1024, 2048])
    kernel_size: int = 5
    n_groups: int = 8
    diffusion_step_embed_dim: int = 128
    # vision encoder: ResNet-18 per camera (GroupNorm), then spatial softmax keypoints or avg pool
    pooling: Literal["spatial_softmax", "avg"] = "spatial_softmax"
    n_keypoints: int = 32
    backbone_layers: int = 4
    backbone_norm: Literal["batch", "group"] = "group"
    backbone_weights: str | None = None
    # Random crop of every image to crop_ratio of its height and width at training, the centre
    # crop at inference (diffusion_policy's CropRandomizer: 76 of 84 in its robomimic tasks,
    # 0.9). 1.0: no crop. Part of the policy (saved with it), since inference crops too.
    crop_ratio: float = 0.9
    # qpos and action normalisation. "limits" (diffusion_policy's): each dim's [min, max] over the
    # pair cache -> [-1, 1], so clip_sample's [-1, 1] is the data's range. "mean_std" (ACT's):
    # then clip_sample clamps every action to within clip_sample_range std of the mean.
    normalization: Literal["limits", "mean_std"] = "limits"
    # Floor on max - min per dim ("limits"): a constant dim (e.g. a joint that never moved) maps
    # to 0 and +-limits_min_range / 2 around it to +-1, instead of dividing by ~0.
    # diffusion_policy leaves dims with a range below 1e-4 unscaled; 0.02 is ACT's std floor
    # (data.std_min, 0.01) as a half-range, in joint units (rad).
    limits_min_range: float = 0.02
    # Action dims predicted relative to the same dim of the current qpos (a_{t+j} - qpos_t, with
    # the pair cache's delta statistics); the rest absolute. () (ACT's and diffusion_policy's
    # code): all absolute. See corract/policies/base.py.
    relative_dims: tuple[int, ...] = ()
    # noise scheduler (own implementation, corract/nn/schedulers.py)
    num_train_timesteps: int = 100
    num_inference_steps: int = 100
    scheduler: Literal["ddpm", "ddim"] = "ddpm"
    beta_schedule: Literal["squaredcos_cap_v2", "linear"] = "squaredcos_cap_v2"
    beta_start: float = 1e-4  # linear schedule only
    beta_end: float = 0.02
    clip_sample: bool = True
    clip_sample_range: float = 1.0
    # EMA with diffusion_policy's power schedule: decay = 1 - (1 + step / inv_gamma) ** -power
    use_ema: bool = True
    ema_power: float = 0.75
    ema_inv_gamma: float = 1.0
    ema_min_decay: float = 0.0
    ema_max_decay: float = 0.9999
    ema_update_after_step: int = 0

    def __post_init__(self) -> None:
        if self.horizon < 1 or self.n_action_steps < 1 or self.n_action_steps > self.horizon:
            raise ValueError("need 1 <= n_action_steps <= horizon")
        if self.n_obs_steps not in (1, 2):
            raise ValueError("n_obs_steps must be 1 or 2 (the data serves frames t-gap and t)")
        if not self.down_dims or min(self.down_dims) < 1:
            raise ValueError("down_dims must be a non-empty list of positive widths")
        if self.horizon % (2 ** (len(self.down_dims) - 1)):
            raise ValueError(
                f"horizon ({self.horizon}) must be divisible by 2^(len(down_dims)-1) = "
                f"{2 ** (len(self.down_dims) - 1)} (the U-Net halves it at each level)"
            )
        if any(d % self.n_groups for d in self.down_dims):
            raise ValueError(
                f"every down_dims width must be a multiple of n_groups ({self.n_groups})"
            )
        if self.kernel_size < 1 or self.kernel_size % 2 == 0:
            raise ValueError("kernel_size must be odd and positive")
        if self.backbone_layers not in (3, 4):
            raise ValueError("backbone_layers must be 3 or 4")
        if self.n_keypoints < 1:
            raise ValueError("n_keypoints must be positive")
        if self.num_train_timesteps < 1:
            raise ValueError("num_train_timesteps must be positive")
        if not 1 <= self.num_inference_steps <= self.num_train_timesteps:
            raise ValueError("num_inference_steps must be in 1..num_train_timesteps")
        if not 0.0 < self.crop_ratio <= 1.0:
            raise ValueError("crop_ratio must be in (0, 1] (1: no crop)")
        if self.limits_min_range <= 0:
            raise ValueError("limits_min_range must be positive")
        if not 0.0 <= self.ema_min_decay <= self.ema_max_decay < 1.0:
            raise ValueError("need 0 <= ema_min_decay <= ema_max_decay < 1")
