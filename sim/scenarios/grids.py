"""Grid scenarios: `monte_carlo` (arm initial pose) and `grayscale` (target offset x speed).

Both expose `cells()`; `make_env(name, seed, cell=i)` or `reset(options={"cell": i})` picks one.
Without a cell, the env draws one per episode from the episode seed's own cell stream
(`Scenario.draw_cell`), so the start's draws are those of `standard` with the same seed.

- monte_carlo: the arm starts at HOME_Q + (dq1, dq2, 0, 0, 0, 0) over the grid
  `dq1_values` x `dq2_values` (rad); the target starts as in `standard` (the same seed gives the
  same target start).
- grayscale: images are turned gray (luma, 3 equal channels) at test time; the grid is the target's
  initial lateral offset from the arm axis (y, m) x its speed (m/s); it starts at the middle of
  `target_start_x` and moves straight toward the arm (heading -x), yaw as in `standard` (the same
  seed gives the same yaw).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from sim.config import SimConfig
from sim.piper import JOINT_LOWER, JOINT_UPPER
from sim.scenarios.base import EpisodeStart, Scenario, register


@dataclass(frozen=True)
class MonteCarloParams:
    dq1_values: tuple[float, ...] = (-0.4, -0.2, 0.0, 0.2, 0.4)
    dq2_values: tuple[float, ...] = (-0.3, -0.15, 0.0, 0.15, 0.3)


@register("monte_carlo")
class MonteCarlo(Scenario):
    Params = MonteCarloParams

    def cells(self) -> list[dict[str, Any]]:
        return [
            {"dq1": a, "dq2": b} for a in self.params.dq1_values for b in self.params.dq2_values
        ]

    def start(self, config: SimConfig, rng: np.random.Generator, cell: int | None) -> EpisodeStart:
        c = self.cells()[cell]  # never None: Scenario.reset requires a grid's cell
        start = super().start(config, rng, cell)
        q = start.arm_q.copy()
        q[0] += c["dq1"]
        q[1] += c["dq2"]
        return EpisodeStart(
            np.clip(q, JOINT_LOWER, JOINT_UPPER),
            start.gripper,
            start.target_xy,
            start.target_yaw,
            start.target_velocity,
        )


@dataclass(frozen=True)
class GrayscaleParams:
    lateral_offsets: tuple[float, ...] = (-0.08, -0.04, 0.0, 0.04, 0.08)
    speeds: tuple[float, ...] = (0.006, 0.008, 0.010, 0.012)


@register("grayscale")
class Grayscale(Scenario):
    Params = GrayscaleParams

    def cells(self) -> list[dict[str, Any]]:
        return [
            {"lateral_offset": y, "speed": v}
            for y in self.params.lateral_offsets
            for v in self.params.speeds
        ]

    def start(self, config: SimConfig, rng: np.random.Generator, cell: int | None) -> EpisodeStart:
        c = self.cells()[cell]  # never None: Scenario.reset requires a grid's cell
        start = super().start(config, rng, cell)  # the default draws, so the yaw pairs
        x = 0.5 * sum(config.target_start_x)
        return EpisodeStart(
            start.arm_q,
            start.gripper,
            np.array([x, c["lateral_offset"]]),
            start.target_yaw,
            np.array([-c["speed"], 0.0]),
        )

    def process_images(
        self, images: dict[str, np.ndarray], t: float, env: Any
    ) -> dict[str, np.ndarray]:
        out = {}
        for name, img in images.items():
            gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)  # (H, W)
            out[name] = np.repeat(gray[..., None], 3, axis=-1)  # (H, W, 3)
        return out
