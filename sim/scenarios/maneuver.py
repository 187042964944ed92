"""`target_maneuver`: a sudden change of the target's velocity mid-approach.

At a time uniform in [`t_min`, `t_max`] s, the stage's velocity is turned by an angle of
`min_turn_deg`..`max_turn_deg` (random sign) and scaled by a factor in `speed_scale`, as if the
target fired a thruster; positions stay physical (only the compliance state's velocity changes).
If the target is already grasped then, nothing happens.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.config import SimConfig
from sim.scenarios.base import EpisodeStart, Scenario, register


@dataclass(frozen=True)
class ManeuverParams:
    t_min: float = 3.0
    t_max: float = 8.0
    min_turn_deg: float = 20.0
    max_turn_deg: float = 50.0
    speed_scale: tuple[float, float] = (0.8, 1.5)


@register("target_maneuver")
class TargetManeuver(Scenario):
    Params = ManeuverParams

    def start(self, config: SimConfig, rng: np.random.Generator, cell: int | None) -> EpisodeStart:
        p = self.params
        start = super().start(config, rng, cell)
        self.t_event = float(rng.uniform(p.t_min, p.t_max))
        turn = np.deg2rad(rng.uniform(p.min_turn_deg, p.max_turn_deg)) * rng.choice([-1.0, 1.0])
        self.turn, self.scale = float(turn), float(rng.uniform(*p.speed_scale))
        self.fired = False
        return start

    def before_step(self, platform: Any, t: float) -> None:
        if self.fired or t < self.t_event:
            return
        self.fired = True
        if platform.constraint_id is not None:
            return
        c, s = np.cos(self.turn), np.sin(self.turn)
        vx, vy = platform.stage_velocity
        platform.set_stage_velocity(self.scale * np.array([c * vx - s * vy, s * vx + c * vy]))
