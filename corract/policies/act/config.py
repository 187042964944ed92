"""ACT configuration (the transformer sizes; shared facts such as k and image size come from the
data features, never from here)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from corract.config import RecipeConfig

# ACT's recipe (tonyzhaozh/act imitate_episodes.py / detr main.py): AdamW lr 1e-5, backbone 1e-5,
# weight decay 1e-4 on every weight, torch's default betas and eps, a constant rate, no gradient
# clipping. Its backbone rate fine-tunes ImageNet weights; here it equals the main rate anyway.
ACT_RECIPE = RecipeConfig(lr=1e-5, lr_backbone=1e-5, weight_decay=1e-4, scheduler="constant")


@dataclass(frozen=True)
class ACTConfig:
    """ACT (Zhao et al. 2023) sizes and loss weights.

    Defaults are the ACT paper's (and this paper's) sizes; params.yaml shrinks them per profile.
    """

    d_model: int = 512
    dim_feedforward: int = 3200
    n_heads: int = 8
    n_encoder_layers: int = 4
    n_decoder_layers: int = 7
    n_vae_encoder_layers: int = 4
    latent_dim: int = 32
    kl_weight: float = 10.0
    dropout: float = 0.1
    pre_norm: bool = False  # ACT uses post-norm layers
    # The paper: "the decoder's Query uses fixed positional embeddings" (ACT learns them).
    query_pos: Literal["fixed", "learned"] = "fixed"
    # ResNet-18 depth: 4 = full (32x down, 512 ch); 3 = truncated after layer3 (16x down, 256 ch).
    backbone_layers: int = 4
    # ACT freezes BatchNorm because it starts from ImageNet weights; from scratch (the default
    # here: nothing can be downloaded) the statistics must be learned, so plain BatchNorm.
    backbone_norm: Literal["batch", "group"] = "batch"
    backbone_weights: str | None = None  # a torchvision resnet18 state_dict saved with torch.save
    # False: one ResNet-18 per camera (the paper: "independent ... backbones"). True: one ResNet-18
    # for every camera, as ACT's code runs backbones[0]; all frames then go through it as one
    # batch (the cpu profile: a third of the backbone weights, and faster at batch 1).
    shared_backbone: bool = False
    # Action dims predicted relative to the same dim of the current qpos (a_{t+j} - qpos_t, with
    # the pair cache's delta statistics); the rest absolute. () (ACT's and diffusion_policy's
    # code): all absolute. See corract/policies/base.py.
    relative_dims: tuple[int, ...] = ()
    # True: the proprio token also reads qpos_t - qpos_{t-gap} (`prev_qpos`), so the policy sees
    # how the arm moves (with relative targets it cannot brake a held target otherwise). False:
    # qpos only, as ACT.
    state_velocity: bool = False
    # Dims of `effort` (the joint torques J1..J6, then the finger force: dim 6) that the proprio
    # token also reads, normalised by the pair cache's effort statistics. () (ACT): none.
    state_effort: tuple[int, ...] = ()
    # Training only: every sample's images shifted by a random -s..s pixels in x and y, edges
    # replicated (DrQ's random shift for encoders trained from scratch on few demonstrations);
    # a camera's current and previous frames shift alike, so the shift adds no motion. 0 (ACT):
    # none. Inference never shifts.
    shift_pixels: int = 0
    # > 0: the proprio token also reads the grip clock, seconds since the finger force (the last
    # effort dim) first reached `grip_onset_force` N in the episode (`corract.data.grip`), capped
    # at this many seconds and scaled to [0, 1]: how far past the grasp the arm is, which
    # nothing else it reads says. 0 (ACT): none.
    grip_clock_seconds: float = 0.0
    grip_onset_force: float = 3.0
    # > 0: the loss adds this weight x the L1 of the chunk's step-to-step differences against the
    # demonstration's (`motion_l1`), so the motion inside a chunk is fitted, not only the poses.
    # 0 (ACT): none.
    motion_weight: float = 0.0
    # Non-empty: a learned hold. A second head reads the decoder's outputs and predicts, for each
    # chunk step, whether the demonstration's targets on these action dims are at rest for good
    # from that step on (within `hold_rest_rad`; `corract.data.grip.at_rest`), trained with a
    # binary cross-entropy of weight `hold_weight`. At inference, from the first query whose
    # current step it predicts at rest (probability > `hold_threshold`), the policy keeps these
    # dims of every chunk at that step's targets until `reset`: a demonstration that ends at
    # rest is imitated as ending at rest, not as a pose regressed anew at every query, whose
    # bias of a few mrad/s keeps a held target moving (results/hold-recipe/). The other dims
    # (the gripper) stay the network's. () (ACT): no hold head.
    hold_dims: tuple[int, ...] = ()
    hold_rest_rad: float = 0.005
    hold_weight: float = 1.0
    hold_threshold: float = 0.5

    def __post_init__(self) -> None:
        if self.d_model < 1 or self.dim_feedforward < 1:
            raise ValueError("d_model and dim_feedforward must be positive")
        if self.n_heads < 1 or self.d_model % self.n_heads:
            raise ValueError(
                f"d_model ({self.d_model}) must be a multiple of n_heads ({self.n_heads})"
            )
        if self.d_model % 2:
            raise ValueError("d_model must be even (2D sine positional encoding)")
        if min(self.n_encoder_layers, self.n_decoder_layers, self.n_vae_encoder_layers) < 1:
            raise ValueError("every transformer stack needs at least 1 layer")
        if self.latent_dim < 1:
            raise ValueError("latent_dim must be positive")
        if self.kl_weight < 0:
            raise ValueError("kl_weight must be non-negative")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError("dropout must be in [0, 1)")
        if self.shift_pixels < 0:
            raise ValueError("shift_pixels must be >= 0 (0: no shift)")
        if self.grip_clock_seconds < 0:
            raise ValueError("grip_clock_seconds must be >= 0 (0: no grip clock)")
        if self.grip_onset_force <= 0:
            raise ValueError("grip_onset_force must be positive (N)")
        if self.motion_weight < 0:
            raise ValueError("motion_weight must be >= 0 (0: no motion loss)")
        if len(set(self.hold_dims)) != len(self.hold_dims) or any(d < 0 for d in self.hold_dims):
            raise ValueError(f"hold_dims must be distinct action dims >= 0, got {self.hold_dims}")
        if self.hold_rest_rad < 0 or self.hold_weight < 0:
            raise ValueError("hold_rest_rad and hold_weight must be >= 0")
        if not 0.0 < self.hold_threshold < 1.0:
            raise ValueError("hold_threshold must be a probability in (0, 1)")
        if self.backbone_layers not in (3, 4):
            raise ValueError("backbone_layers must be 3 (truncated after layer3) or 4 (full)")
