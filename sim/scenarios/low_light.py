"""`low_light`: dim light plus sensor gain and noise.

`low_light`: the renderer's light is dimmed, then a sensor model brings the exposure back up:
image = clip(gain * render + read noise + shot noise), with Gaussian read noise of `read_noise`
grey levels and shot noise whose standard deviation grows as sqrt(gain * render). Noise is drawn
from the episode's image generator (seeded by the episode seed). The renderer's background (the
void beyond the table, pure white) is unlit; it is dimmed by the ratio of the light levels
(ambient + diffuse) so the whole view is dark, not only the lit objects.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.cameras import Lighting
from sim.scenarios.base import Scenario, register


@dataclass(frozen=True)
class LowLightParams:
    ambient: float = 0.12  # TinyRenderer ambient coefficient (standard: 0.55)
    diffuse: float = 0.15  # diffuse coefficient (standard: 0.5)
    gain: float = 2.5  # sensor gain applied after rendering
    read_noise: float = 6.0  # grey levels (std) added at the sensor
    shot_noise: float = 0.6  # std = shot_noise * sqrt(gain * level)


@register("low_light")
class LowLight(Scenario):
    """Dim light plus sensor gain and noise."""

    Params = LowLightParams

    def lighting(self) -> Lighting:
        return Lighting(ambient=self.params.ambient, diffuse=self.params.diffuse, specular=0.02)

    def process_images(
        self, images: dict[str, np.ndarray], t: float, env: Any
    ) -> dict[str, np.ndarray]:
        p, rng = self.params, self.image_rng
        normal = Lighting()
        dim = (p.ambient + p.diffuse) / (normal.ambient + normal.diffuse)
        out = {}
        for name, img in images.items():
            x = img.astype(np.float32)
            x[(img == 255).all(axis=-1)] *= dim  # the unlit background
            x *= p.gain
            std = np.sqrt(p.read_noise**2 + (p.shot_noise**2) * x)
            x = x + std * rng.standard_normal(img.shape, dtype=np.float32)
            out[name] = np.clip(x, 0, 255).astype(np.uint8)
        return out
