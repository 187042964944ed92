"""Scenario base class and the registry (name -> Scenario class, filled by `@register`).

A scenario decides an episode's start (target position, heading, speed, yaw; arm pose), may act on
the bench during the episode (`before_step`, e.g. a manoeuvre), may add bodies of its own to the
scene (`build_scene`, once per world, e.g. occluders) and pose them for each frame
(`before_render`), and may alter the rendered images (`process_images`, e.g. low light, lens
blackouts). Its parameters are a small frozen dataclass (`Params`), overridable through
`make_env(name, **params)`. Everything random comes from the generators handed to `reset`, which
the env derives from the episode seed.

Default start (every scenario unless it overrides `start`): the workpiece centre uniform in
`SimConfig.target_start_x` x `target_start_y`; it moves toward the arm (-x) turned by a uniform
angle within +-`heading_cone_deg`, at a speed uniform in `target_speed_range`; its yaw is uniform in
+-`target_yaw_range_deg`; the arm starts at `sim.platform.HOME_Q` with the gripper open.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from sim.cameras import Lighting
from sim.config import SimConfig
from sim.piper import GRIPPER_STROKE
from sim.platform import HOME_Q


class UnknownNameError(KeyError, ValueError):
    """An unknown scenario, override or cell; the message lists the valid names."""

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0]) if self.args else ""


@dataclass(frozen=True)
class NoParams:
    """A scenario without parameters of its own."""


@dataclass(frozen=True)
class EpisodeStart:
    arm_q: np.ndarray  # (6,) rad
    gripper: float  # m of opening
    target_xy: np.ndarray  # (2,) m
    target_yaw: float  # rad
    target_velocity: np.ndarray  # (2,) m/s


class Scenario:
    """One experiment family. Subclasses set `name` (by `@register`) and `Params`."""

    name: ClassVar[str] = ""
    Params: ClassVar[type] = NoParams

    def __init__(self, params: Any = None) -> None:
        self.params = params if params is not None else self.Params()
        if not isinstance(self.params, self.Params):
            raise TypeError(f"scenario {self.name!r}: params must be {self.Params.__name__}")

    # ---------------------------------------------------------------- description
    def spec(self) -> dict[str, Any]:
        """Name and parameters, JSON-serialisable (tuples become lists)."""
        params = {k: _jsonable(v) for k, v in dataclasses.asdict(self.params).items()}
        return {"name": self.name, "params": params}

    def cells(self) -> list[dict[str, Any]]:
        """Grid cells of a grid scenario (empty otherwise)."""
        return []

    def draw_cell(self, cell_rng: np.random.Generator) -> int | None:
        """A cell uniform over the grid (None without one), from the env's own cell stream.

        A stream of its own, so that drawing a cell never shifts the start's draws (`rng`).
        """
        n = len(self.cells())
        return int(cell_rng.integers(n)) if n else None

    def lighting(self) -> Lighting:
        return Lighting()

    # ---------------------------------------------------------------- episode hooks
    def reset(
        self,
        config: SimConfig,
        rng: np.random.Generator,
        image_rng: np.random.Generator,
        cell: int | None,
    ) -> EpisodeStart:
        """Start a new episode; `rng` drives physics choices, `image_rng` image effects.

        A grid scenario needs its `cell` (CaptureEnv draws one with `draw_cell` if none is fixed).
        """
        if cell is not None:
            self._check_cell(cell)
        elif self.cells():
            raise ValueError(
                f"scenario {self.name!r} is a grid: reset needs a cell (0..{len(self.cells()) - 1})"
            )
        self.image_rng = image_rng
        return self.start(config, rng, cell)

    def start(self, config: SimConfig, rng: np.random.Generator, cell: int | None) -> EpisodeStart:
        x = rng.uniform(*config.target_start_x)
        y = rng.uniform(*config.target_start_y)
        heading = np.pi + np.deg2rad(rng.uniform(-config.heading_cone_deg, config.heading_cone_deg))
        speed = rng.uniform(*config.target_speed_range)
        yaw = np.deg2rad(rng.uniform(-config.target_yaw_range_deg, config.target_yaw_range_deg))
        return EpisodeStart(
            arm_q=HOME_Q.copy(),
            gripper=GRIPPER_STROKE,
            target_xy=np.array([x, y]),
            target_yaw=float(yaw),
            target_velocity=speed * np.array([np.cos(heading), np.sin(heading)]),
        )

    def before_step(self, platform: Any, t: float) -> None:
        """Act on the bench before the physics of the control step starting at time `t`."""

    def build_scene(self, bc: Any, config: SimConfig) -> None:
        """Add the scenario's own bodies to a new world (BulletClient `bc`); default: none.

        Called once per PyBullet world, before `Platform` saves the state that every episode's
        reset restores (restoreState fails once the number of bodies differs), so bodies made here
        come back with every reset and every rebuilt or unpickled env.
        """

    def before_render(self, platform: Any, t: float) -> None:
        """Pose the bodies of `build_scene` for the frame of time `t` (called before a render)."""

    def process_images(
        self, images: dict[str, np.ndarray], t: float, env: Any
    ) -> dict[str, np.ndarray]:
        """Alter the rendered images of time `t` (uint8 (H, W, 3) each)."""
        return images

    def _check_cell(self, cell: int) -> None:
        n = len(self.cells())
        if n == 0:
            raise UnknownNameError(
                f"scenario {self.name!r} has no grid cells; cell={cell} is not valid"
            )
        if not 0 <= cell < n:
            raise UnknownNameError(
                f"scenario {self.name!r}: cell must be in 0..{n - 1}, got {cell}"
            )


def _jsonable(v: Any) -> Any:
    if isinstance(v, tuple | list):
        return [_jsonable(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, np.generic):
        return v.item()
    return v


REGISTRY: dict[str, type[Scenario]] = {}


def register(name: str) -> Callable[[type[Scenario]], type[Scenario]]:
    """Class decorator: add a Scenario subclass to REGISTRY under `name`."""

    def wrap(cls: type[Scenario]) -> type[Scenario]:
        if name in REGISTRY:
            raise ValueError(f"scenario {name!r} registered twice")
        if not dataclasses.is_dataclass(cls.Params):
            raise TypeError(f"scenario {name!r}: Params must be a frozen dataclass")
        cls.name = name
        REGISTRY[name] = cls
        return cls

    return wrap


def get_scenario(name: str) -> type[Scenario]:
    if name not in REGISTRY:
        raise UnknownNameError(f"unknown scenario {name!r}; registered: {sorted(REGISTRY)}")
    return REGISTRY[name]
