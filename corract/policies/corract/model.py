"""Inter-frame correlation ACT: ACT plus cost tokens of the correlation camera's two frames.

F_t and F_{t-1} both come from the correlation camera's own ResNet-18 (shared weights for the two
frames, before the 1x1 input projection), feed `CorrelationNet`, and its H*W*2 cost tokens join
the encoder input after the visual tokens (paper profile: 900 + 2 + 600 = 1502 tokens).

At inference the previous frame's features are cached: when `prev_images[cam]` equals the frame
that was current at the last call, F_{t-1} is reused, so correlation costs the cost volume and
the small nets only, not a second ResNet pass (`cache_hits` / `cache_misses` count this).
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor, nn

from corract.config import InferenceConfig
from corract.nn.correlation import CorrelationNet
from corract.policies.act.config import ACT_RECIPE
from corract.policies.act.model import ACTPolicy, Feats
from corract.policies.base import PolicyFeatures
from corract.policies.corract.config import CorrACTConfig
from corract.policies.registry import register_policy


@register_policy("corract", CorrACTConfig, ACT_RECIPE)  # ACT's recipe
class CorrACTPolicy(ACTPolicy):
    name = "corract"

    def __init__(
        self,
        config: CorrACTConfig,
        features: PolicyFeatures | dict[str, Any],
        stats: dict[str, Any] | None,
        inference: InferenceConfig | None = None,
    ) -> None:
        super().__init__(config, features, stats, inference)
        c = config
        self.correlation = CorrelationNet(
            self.feat_hw,
            c.d_model,
            c.n_heads,
            c.dim_feedforward,
            n_latents=c.n_cost_latents,
            n_blocks=c.n_cost_blocks,
            scale=c.cost_scale,
            kernel=c.cost_kernel,
            n_cnn_layers=c.cost_cnn_layers,
            dropout=c.dropout,
        )
        # the cost volume uses the raw backbone features (C channels); the CNN maps to d_model
        self.cost_type = nn.Parameter(torch.randn(1, 1, c.d_model) * 0.02)  # marks cost tokens
        self._cache: tuple[Tensor, Tensor] | None = None
        self.cache_hits = 0
        self.cache_misses = 0

    @property
    def prev_cameras(self) -> tuple[str, ...]:
        return (self.features.correlation_camera,)

    def reset(self) -> None:
        super().reset()
        self._cache = None

    def backbone_features(self, obs: dict[str, Any]) -> tuple[Feats, Feats]:
        cams, cam = self.features.cameras, self.features.correlation_camera
        self.check_images(obs["images"], cams, "images")
        if "prev_images" not in obs:
            raise KeyError(f"prev_images: policy corract needs the previous frame of {cam!r}")
        self.check_images(obs["prev_images"], (cam,), "prev_images")
        img, prev_img = obs["images"][cam], obs["prev_images"][cam]
        use_cache = not self.training and not torch.is_grad_enabled()
        hit = (
            use_cache
            and self._cache is not None
            and self._cache[0].shape == prev_img.shape
            and torch.equal(self._cache[0], prev_img)
        )
        jobs = [(c, obs["images"][c]) for c in cams]
        if not hit:  # F_{t-1} from the same pass: (2B, 3, H, W) through the camera's ResNet
            jobs.append((cam, prev_img))
        if use_cache:
            self.cache_hits += int(hit)
            self.cache_misses += int(not hit)
        feats = self.run_backbones(jobs)
        cur = dict(zip(cams, feats[: len(cams)], strict=True))
        f_prev = self._cache[1] if hit else feats[-1]
        if use_cache:
            self._cache = (img.clone(), cur[cam])
        return cur, {cam: f_prev}

    def extra_tokens(self, obs: dict[str, Any], cur: Feats, prev: Feats) -> tuple[Tensor, Tensor]:
        cam = self.features.correlation_camera
        tokens, pos = self.correlation(cur[cam], prev[cam])  # (B, L*hw, d) each
        return tokens, pos + self.cost_type
