"""`camera_occlusion` and `target_occlusion`: image-space occluders, seeded by the episode seed.

Both draw their events at reset from the episode's image generator, so the same seed gives the same
occlusions. Simplification: occluders are painted into the images (no 3-D bodies), which keeps the
render cost unchanged and the physics untouched.

- camera_occlusion: `events` intervals, each on one random camera, of `min_seconds`..`max_seconds`,
  starting uniformly in [0, `window_seconds`]; an event is a full blackout with probability
  `blackout_prob`, else a grey rectangle covering `cover_fraction` of the image's width and height.
- target_occlusion: the target's projected bounding box (with `margin` px) is covered by a
  textured panel in every camera while an occlusion interval is active: intervals of
  `min_seconds`..`max_seconds` separated by gaps of `min_gap`..`max_gap` seconds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.assets.make_urdf import BODY_SIZE, FIN_SIZE
from sim.config import SimConfig
from sim.scenarios.base import EpisodeStart, Scenario, register


@dataclass(frozen=True)
class CameraOcclusionParams:
    events: int = 4
    window_seconds: float = 20.0
    min_seconds: float = 1.0
    max_seconds: float = 3.0
    blackout_prob: float = 0.5
    cover_fraction: float = 0.6


@register("camera_occlusion")
class CameraOcclusion(Scenario):
    """Random blackouts or large occluders over random cameras and times."""

    Params = CameraOcclusionParams

    def start(self, config: SimConfig, rng: np.random.Generator, cell: int | None) -> EpisodeStart:
        p, r = self.params, self.image_rng
        self.events = []
        for _ in range(p.events):
            t0 = r.uniform(0.0, p.window_seconds)
            cam = config.cameras[r.integers(len(config.cameras))]
            box = (r.uniform(0, 1 - p.cover_fraction), r.uniform(0, 1 - p.cover_fraction))
            shade = int(r.integers(40, 160))
            blackout = bool(r.random() < p.blackout_prob)
            self.events.append(
                (t0, t0 + r.uniform(p.min_seconds, p.max_seconds), cam, blackout, box, shade)
            )
        return super().start(config, rng, cell)

    def process_images(
        self, images: dict[str, np.ndarray], t: float, env: Any
    ) -> dict[str, np.ndarray]:
        frac = self.params.cover_fraction
        for t0, t1, cam, blackout, (bx, by), shade in self.events:
            if not t0 <= t < t1 or cam not in images:
                continue
            img = images[cam]
            if blackout:
                img[:] = 0
            else:
                h, w = img.shape[:2]
                y0, x0 = int(by * h), int(bx * w)
                img[y0 : y0 + int(frac * h), x0 : x0 + int(frac * w)] = shade
        return images


@dataclass(frozen=True)
class TargetOcclusionParams:
    min_seconds: float = 1.0
    max_seconds: float = 2.5
    min_gap: float = 1.0
    max_gap: float = 3.0
    margin: int = 4  # px around the projected target


@register("target_occlusion")
class TargetOcclusion(Scenario):
    """Panels that hide the target in every view, intermittently."""

    Params = TargetOcclusionParams

    def start(self, config: SimConfig, rng: np.random.Generator, cell: int | None) -> EpisodeStart:
        p, r = self.params, self.image_rng
        self.intervals, t = [], r.uniform(0.0, p.max_gap)
        while t < config.episode_seconds:
            d = r.uniform(p.min_seconds, p.max_seconds)
            self.intervals.append((t, t + d))
            t += d + r.uniform(p.min_gap, p.max_gap)
        self.panel_shade = int(r.integers(60, 200))
        return super().start(config, rng, cell)

    def _corners(self, env: Any) -> np.ndarray:
        x, y, z, yaw = env.platform.target_pose()
        hx, hy = BODY_SIZE[0] / 2, BODY_SIZE[1] / 2
        zs = (z - BODY_SIZE[2] / 2, z + BODY_SIZE[2] / 2 + FIN_SIZE[2])
        c, s = np.cos(yaw), np.sin(yaw)
        pts = [
            (x + c * dx - s * dy, y + s * dx + c * dy, zz)
            for dx in (-hx, hx)
            for dy in (-hy, hy)
            for zz in zs
        ]
        return np.array(pts)  # (8, 3)

    def process_images(
        self, images: dict[str, np.ndarray], t: float, env: Any
    ) -> dict[str, np.ndarray]:
        if not any(t0 <= t < t1 for t0, t1 in self.intervals):
            return images
        corners = self._corners(env)
        m = self.params.margin
        for name, img in images.items():
            uv = env.cameras.project(name, corners)
            uv = uv[np.isfinite(uv).all(axis=1)]
            if not len(uv):
                continue
            h, w = img.shape[:2]
            u0, v0 = np.clip(np.floor(uv.min(axis=0)) - m, 0, [w, h]).astype(int)
            u1, v1 = np.clip(np.ceil(uv.max(axis=0)) + m, 0, [w, h]).astype(int)
            if u1 <= u0 or v1 <= v0:
                continue
            # a striped panel: texture so the occluder is an object, not a hole in the image
            rows = np.arange(v0, v1)[:, None]
            stripes = ((rows // 3) % 2).astype(np.uint8) * 30  # (rows, 1)
            img[v0:v1, u0:u1] = (self.panel_shade + stripes)[..., None]
        return images
