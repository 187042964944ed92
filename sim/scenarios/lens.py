"""`camera_occlusion`: the lens's blackouts and obstructions, painted into the images, seeded.

Everything is drawn at reset from the episode's image generator, so the same seed gives the same
events: `events` intervals, each on one random camera, of `min_seconds`..`max_seconds`, starting
uniformly in [0, `window_seconds`]; an event is a full blackout with probability `blackout_prob`,
else a grey rectangle covering `cover_fraction` of the image's width and height. (Occluders in
the scene itself are `target_occlusion`, sim/scenarios/occlusion.py.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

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
