"""Diffusion Policy (CNN variant, Chi et al. 2023), as real-stanford/diffusion_policy builds it.

Observation encoder: one ResNet-18 per camera with GroupNorm, then spatial-softmax keypoints
(robomimic / diffusion_policy; `pooling: avg` for global average pooling), a Linear + ReLU; the
features of n_obs_steps = 2 frames (t - gap and t) and the normalised qpos at both form the global
condition of a ConditionalUnet1D. Trained to predict the noise (epsilon) of DDPM with 100 steps;
inference runs `num_inference_steps` of DDPM (default 100) or DDIM from pure noise with the EMA
weights and predicts `horizon` actions starting at t, of which `n_action_steps` are executed
before predicting again (no temporal aggregation, as in diffusion_policy).

EMA: diffusion_policy's EMAModel power schedule, decay = 1 - (1 + step / inv_gamma) ^ -power,
clamped to [min_decay, max_decay] (0 at the first step, i.e. a copy).

Normalisation (`normalization: limits`, diffusion_policy's `get_normalizer(mode='limits')`): qpos
and actions are mapped from each dim's [min, max] over the pair cache to [-1, 1], so the
sampler's clip_sample ([-1, 1]) bounds actions by the demonstrations' range. (Mean/std with the
same clip would clamp every action to within one std of the mean.) Images: a random crop to
`crop_ratio` of the frame at training, the centre crop at inference (CropRandomizer).
"""

from __future__ import annotations

import copy
from typing import Any

import torch
from torch import Tensor, nn

from corract.config import InferenceConfig
from corract.nn.resnet import ResNetBackbone
from corract.nn.schedulers import NoiseScheduler
from corract.nn.unet1d import ConditionalUnet1D
from corract.policies.base import Policy, PolicyFeatures, _stat, need_stats
from corract.policies.dp.config import DP_RECIPE, DPConfig
from corract.policies.registry import register_policy


class SpatialSoftmax(nn.Module):
    """(B, C, H, W) -> (B, 2K): expected (x, y) in [-1, 1] of K learned keypoint heat maps."""

    def __init__(self, in_ch: int, height: int, width: int, n_keypoints: int) -> None:
        super().__init__()
        self.keypoints = nn.Conv2d(in_ch, n_keypoints, 1)
        ys, xs = torch.meshgrid(
            torch.linspace(-1, 1, height), torch.linspace(-1, 1, width), indexing="ij"
        )
        self.register_buffer(
            "grid", torch.stack((xs, ys), -1).view(height * width, 2), persistent=False
        )

    def forward(self, x: Tensor) -> Tensor:
        b = x.shape[0]
        heat = self.keypoints(x).flatten(2).softmax(-1)  # (B, K, HW)
        return (heat @ self.grid).view(b, -1)  # (B, K, 2) -> (B, 2K)


LIMIT_KEYS = ("qpos_min", "qpos_max", "action_min", "action_max")


def _limit(stats: dict[str, Any] | None, key: str, dim: int, default: float) -> Tensor:
    if stats is not None and key not in stats:
        raise ValueError(
            f"stats: missing {key!r}: policy dp with normalization 'limits' needs the min and max "
            "of qpos and action; a pair cache (or a DP policy file) from before they were stored "
            "has only mean and std: rebuild the cache with `corract data pairs` (and retrain)"
        )
    return _stat(stats, key, dim, default)


def limits_affine(lo: Tensor, hi: Tensor, min_range: float) -> tuple[Tensor, Tensor]:
    """(centre, half range) of the map [lo, hi] -> [-1, 1]; the range is floored at min_range."""
    return (hi + lo) / 2, (hi - lo).clamp(min=min_range) / 2


def crop_size(c: DPConfig, f: PolicyFeatures) -> tuple[int, int]:
    """The (height, width) the encoder sees: crop_ratio of the frame, rounded."""
    return (
        max(1, round(f.image_height * c.crop_ratio)),
        max(1, round(f.image_width * c.crop_ratio)),
    )


def crop_images(x: Tensor, height: int, width: int, random: bool) -> Tensor:
    """(B, C, H, W) -> (B, C, height, width): an independent random crop per image, or the centre.

    As diffusion_policy's CropRandomizer: every image of the flattened batch (each sample, each
    observation step) draws its own offset; the same crop size at inference, centred.
    """
    b, _, h, w = x.shape
    if (height, width) == (h, w):
        return x
    if not random:
        top, left = (h - height) // 2, (w - width) // 2
        return x[:, :, top : top + height, left : left + width]
    dev = x.device
    rows = torch.randint(0, h - height + 1, (b, 1), device=dev) + torch.arange(height, device=dev)
    cols = torch.randint(0, w - width + 1, (b, 1), device=dev) + torch.arange(width, device=dev)
    bi = torch.arange(b, device=dev)[:, None, None]  # (B, 1, 1)
    # advanced indices (B, height, 1), (B, 1, width) on (B, H, W, C) -> (B, height, width, C)
    out = x.permute(0, 2, 3, 1)[bi, rows[:, :, None], cols[:, None, :]]
    return out.permute(0, 3, 1, 2)  # (B, C, height, width)


class DPNet(nn.Module):
    """The trainable networks (observation encoder + U-Net); EMA keeps a copy of this."""

    def __init__(self, c: DPConfig, f: PolicyFeatures) -> None:
        super().__init__()
        self.cameras = f.cameras
        self.backbones = nn.ModuleDict(
            {
                cam: ResNetBackbone(c.backbone_layers, c.backbone_norm, c.backbone_weights)
                for cam in f.cameras
            }
        )
        bb = self.backbones[f.cameras[0]]
        h, w = bb.output_hw(*crop_size(c, f))
        feat = 2 * c.n_keypoints
        self.pools = nn.ModuleDict()
        for cam in f.cameras:
            if c.pooling == "spatial_softmax":
                pool: nn.Module = SpatialSoftmax(bb.num_channels, h, w, c.n_keypoints)
                fin = feat
            else:
                pool, fin = nn.Sequential(nn.AdaptiveAvgPool2d(1), nn.Flatten()), bb.num_channels
            self.pools[cam] = nn.Sequential(pool, nn.Linear(fin, feat), nn.ReLU())
        self.obs_dim = len(f.cameras) * feat + f.state_dim
        self.unet = ConditionalUnet1D(
            f.action_dim,
            c.n_obs_steps * self.obs_dim,
            list(c.down_dims),
            c.kernel_size,
            c.n_groups,
            c.diffusion_step_embed_dim,
        )

    def encode(self, images: dict[str, Tensor], qpos: Tensor) -> Tensor:
        """images {cam: (B*n_obs, 3, H, W) normalised}, qpos (B, n_obs, D) -> (B, n_obs*obs_dim)."""
        b, n_obs = qpos.shape[:2]
        feats = [
            self.pools[c](self.backbones[c](images[c])).view(b, n_obs, -1) for c in self.cameras
        ]
        return torch.cat((*feats, qpos), dim=-1).flatten(1)  # (B, n_obs * obs_dim)


@register_policy("dp", DPConfig, DP_RECIPE)
class DiffusionPolicy(Policy):
    name = "dp"

    def __init__(
        self,
        config: DPConfig,
        features: PolicyFeatures | dict[str, Any],
        stats: dict[str, Any] | None,
        inference: InferenceConfig | None = None,
    ) -> None:
        super().__init__(config, features, stats, inference)
        c = config
        f = self.features
        self.limits = c.normalization == "limits"
        if self.limits:
            self.register_buffer("qpos_min", _limit(stats, "qpos_min", f.state_dim, -1.0))
            self.register_buffer("qpos_max", _limit(stats, "qpos_max", f.state_dim, 1.0))
            self.register_buffer("action_min", _limit(stats, "action_min", f.action_dim, -1.0))
            self.register_buffer("action_max", _limit(stats, "action_max", f.action_dim, 1.0))
            if self.relative_dims:
                need_stats(stats, ("delta_min", "delta_max"))
                self.register_buffer("delta_min", _stat(stats, "delta_min", f.action_dim, -1.0))
                self.register_buffer("delta_max", _stat(stats, "delta_max", f.action_dim, 1.0))
            bad = [
                k
                for k in ("qpos", "action")
                if bool((self.get_buffer(f"{k}_min") > self.get_buffer(f"{k}_max")).any())
            ]
            if bad:
                raise ValueError(f"stats: {bad}: min exceeds max")
        self.crop_hw = crop_size(c, f)
        if c.horizon > self.features.chunk_size:
            raise ValueError(
                f"policy.dp.horizon ({c.horizon}) exceeds the chunk size served by the data "
                f"(data.chunk_size = {self.features.chunk_size})"
            )
        self.model = DPNet(c, self.features)
        self.ema_model: DPNet | None = None
        if c.use_ema:
            self.ema_model = copy.deepcopy(self.model).requires_grad_(False)
        self.register_buffer("ema_step", torch.zeros((), dtype=torch.long))
        self.scheduler = NoiseScheduler(
            c.num_train_timesteps,
            c.beta_schedule,
            c.scheduler,
            c.clip_sample,
            c.clip_sample_range,
            c.beta_start,
            c.beta_end,
        )
        self.scheduler.set_timesteps(c.num_inference_steps)

    # ----- normalisation: limits ([min, max] -> [-1, 1]) or the base class's mean/std --------
    def stats(self) -> dict[str, list[float]]:
        out = super().stats()
        if self.limits:
            keys = LIMIT_KEYS + (("delta_min", "delta_max") if self.relative_dims else ())
            out |= {k: self.get_buffer(k).tolist() for k in keys}
        return out

    def _affine(self, key: str) -> tuple[Tensor, Tensor]:
        if key == "action":  # the delta range on relative dims
            lo, hi = self.mixed("action_min", "delta_min"), self.mixed("action_max", "delta_max")
        else:
            lo, hi = self.get_buffer(f"{key}_min"), self.get_buffer(f"{key}_max")
        return limits_affine(lo, hi, self.config.limits_min_range)

    def norm_qpos(self, q: Tensor) -> Tensor:
        if not self.limits:
            return super().norm_qpos(q)
        centre, half = self._affine("qpos")
        return (q - centre) / half

    def norm_action(self, a: Tensor, qpos: Tensor | None = None) -> Tensor:
        if not self.limits:
            return super().norm_action(a, qpos)
        centre, half = self._affine("action")
        return (a - self.action_offset(qpos) - centre) / half

    def unnorm_action(self, a: Tensor, qpos: Tensor | None = None) -> Tensor:
        if not self.limits:
            return super().unnorm_action(a, qpos)
        centre, half = self._affine("action")
        return a * half + centre + self.action_offset(qpos)

    @property
    def prev_cameras(self) -> tuple[str, ...]:
        return self.features.cameras if self.config.n_obs_steps == 2 else ()

    @property
    def execution(self) -> tuple[bool, int]:
        """No temporal aggregation: n_action_steps of each horizon run (diffusion_policy)."""
        return False, self.config.n_action_steps

    def _cond(self, net: DPNet, obs: dict[str, Any]) -> Tensor:
        cams = self.features.cameras
        self.check_images(obs["images"], cams, "images")
        if self.config.n_obs_steps == 2:
            if "prev_images" not in obs or "prev_qpos" not in obs:
                raise KeyError("prev_images / prev_qpos: policy dp with n_obs_steps 2 needs them")
            self.check_images(obs["prev_images"], cams, "prev_images")
            # (B*2, 3, H, W) ordered [b0: t-gap, t; b1: t-gap, t; ...]
            imgs = {
                c: torch.stack((obs["prev_images"][c], obs["images"][c]), 1).flatten(0, 1)
                for c in cams
            }
            qpos = torch.stack((obs["prev_qpos"], obs["qpos"]), 1)  # (B, 2, D)
        else:
            imgs = {c: obs["images"][c] for c in cams}
            qpos = obs["qpos"][:, None]  # (B, 1, D)
        # random crops while training, the centre crop otherwise (validation, inference)
        imgs = {
            c: self.norm_image(crop_images(v, *self.crop_hw, self.training))
            for c, v in imgs.items()
        }
        return net.encode(imgs, self.norm_qpos(qpos))

    def compute_loss(self, batch: dict[str, Any]) -> dict[str, Tensor]:
        hz = self.config.horizon
        x0 = self.norm_action(batch["action"][:, :hz], batch["qpos"])  # (B, Hz, D)
        valid = (~batch["action_is_pad"][:, :hz].bool()).unsqueeze(-1).to(x0.dtype)  # (B, Hz, 1)
        cond = self._cond(self.model, batch)
        noise = torch.randn_like(x0)
        t = torch.randint(0, self.scheduler.T, (x0.shape[0],), device=x0.device)
        pred = self.model.unet(self.scheduler.add_noise(x0, noise, t), t, cond)
        mse = ((pred - noise).pow(2) * valid).sum() / (valid.sum() * x0.shape[-1]).clamp(min=1)
        return {"loss": mse, "mse": mse.detach()}

    @torch.no_grad()
    def predict_action_chunk(self, obs: dict[str, Any]) -> Tensor:
        """Sample `horizon` actions starting at t: (B, horizon, D), unnormalised."""
        net = self.ema_model if self.ema_model is not None else self.model
        cond = self._cond(net, obs)
        b, d = cond.shape[0], self.features.action_dim
        x = torch.randn(b, self.config.horizon, d, device=cond.device)
        for t in self.scheduler.timesteps.tolist():
            ts = torch.full((b,), t, device=cond.device, dtype=torch.long)
            x = self.scheduler.step(net.unet(x, ts, cond), t, x)
        return self.unnorm_action(x, obs["qpos"])

    def ema_decay(self, step: int) -> float:
        c = self.config
        s = max(0, step - c.ema_update_after_step - 1)
        if s <= 0:
            return 0.0
        value = 1 - (1 + s / c.ema_inv_gamma) ** -c.ema_power
        return max(c.ema_min_decay, min(value, c.ema_max_decay))

    @torch.no_grad()
    def on_train_step_end(self) -> None:
        if self.ema_model is None:
            return
        decay = self.ema_decay(int(self.ema_step))
        for ema_p, p in zip(self.ema_model.parameters(), self.model.parameters(), strict=True):
            ema_p.mul_(decay).add_(p.detach(), alpha=1 - decay)
        for ema_b, b in zip(self.ema_model.buffers(), self.model.buffers(), strict=True):
            ema_b.copy_(b)  # BatchNorm statistics (if any) are copied, as diffusion_policy does
        self.ema_step += 1
