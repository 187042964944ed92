"""CaptureEnv: the capture bench as a gymnasium.Env, and `make_env`.

Observation (never privileged): Dict(images=Dict(camera -> Box(0, 255, (H, W, 3), uint8)),
qpos, qvel, effort = Box((7,), float32)): J1..J6 (rad, rad/s, N m) and the gripper (total finger
opening in m, its rate in m/s, the mean finger force in N).
Action: Box((7,), float32) of absolute targets, J1..J6 in rad and the gripper opening in m
(0 .. GRIPPER_STROKE), clipped to the limits of `sim.piper`. One step = `config.substeps` physics
ticks at `config.physics_hz`. An action of another shape, or with a NaN or infinite element, is a
ValueError naming the element, raised before anything changes (the caller may catch it and go on).

`info` (reset and step) carries the privileged state: is_success (strict), relaxed_success,
grasped, target_pose (x, y, z, yaw), target_velocity (vx, vy, yaw rate), target_speed (m/s),
grasp_features (F, 4) with grasp_feature_names (see `Platform.grasp_features`: grasp point and
closing-direction yaw; fins are taken from above), ee_pose (flange xyz + quaternion xyzw),
tcp_position, time (s), step, masd and rms_jerk (j1..j6 over the executed targets so far, the
initial pose first), at_rest_seconds (how long the target has been grasped and below
`rest_speed`), target_lost, episode_seed, cell (the grid cell of this episode, fixed or drawn;
None outside grid scenarios).

Randomness: the episode seed (drawn from the env's generator, or fixed by `reset(seed=...)`)
seeds three independent streams: [seed, 0] the physics start, [seed, 1] image effects, [seed, 2]
the grid cell when none is fixed. So drawing a cell never shifts the start: `monte_carlo` with seed
s starts the target exactly as `standard` with seed s (grayscale sets offset and speed from its
cell by design; its yaw still pairs).

Reset restores everything of an episode: after any actions (and a caught bad one) an episode
equals the same seed in a fresh env bit for bit. If the physics ever went non-finite, Bullet has
dropped the bodies from the simulation for good (see `Platform.poisoned`), so reset then builds a
new world.

Termination: `terminated` when the target has been grasped and at rest for `rest_hold_seconds`
(relaxed success; strict success if the MASD limits also hold), or when the target is lost (the
stage leaves `config.workspace_x/y`). `truncated` at `config.max_steps`.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sim.cameras import Cameras
from sim.config import JOINT_NAMES, SimConfig
from sim.piper import GRIPPER_STROKE, JOINT_LOWER, JOINT_UPPER
from sim.platform import FEATURE_LINKS, Platform
from sim.scenarios import Scenario, UnknownNameError, get_scenario, registered_scenarios
from sim.task import SuccessCriteria, evaluate_episode, joint_metrics

OBS_BOUND = 1e4  # qvel / effort bounds; the values are clipped into the space


class CaptureEnv(gym.Env):
    """Catch the free-floating target with the PIPER_X arm (see the module docstring)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self,
        scenario: Scenario,
        seed: int | None = None,
        config: SimConfig | None = None,
        cell: int | None = None,
    ) -> None:
        self.config = config or SimConfig()
        self.scenario = scenario
        self.cell = cell
        if cell is not None:
            scenario._check_cell(cell)
        self._init_seed = seed
        self._build_bench()
        self.criteria = SuccessCriteria.from_config(self.config)
        h, w = self.config.image_height, self.config.image_width
        lo = np.append(JOINT_LOWER - 0.5, -0.01).astype(np.float32)
        hi = np.append(JOINT_UPPER + 0.5, GRIPPER_STROKE + 0.01).astype(np.float32)
        vec = spaces.Box(-OBS_BOUND, OBS_BOUND, (7,), np.float32)
        self.observation_space = spaces.Dict(
            {
                "images": spaces.Dict(
                    {c: spaces.Box(0, 255, (h, w, 3), np.uint8) for c in self.config.cameras}
                ),
                "qpos": spaces.Box(lo, hi, dtype=np.float32),
                "qvel": vec,
                "effort": vec,
            }
        )
        self.action_space = spaces.Box(
            np.append(JOINT_LOWER, 0.0).astype(np.float32),
            np.append(JOINT_UPPER, GRIPPER_STROKE).astype(np.float32),
            dtype=np.float32,
        )
        self._targets: list[np.ndarray] = []
        self._step = 0
        self._hold = 0.0
        self._grasped = False
        self._done = False
        self.episode_seed: int | None = None
        # The cell of the current episode: `cell` if fixed, else drawn at reset (None before).
        self.episode_cell: int | None = None

    def _build_bench(self) -> None:
        """A new PyBullet world (platform, the scenario's bodies) and the cameras that render it."""
        self.platform = Platform(self.config)
        self.scenario.build_scene(self.platform.bc, self.config)
        self.platform.save_state()  # reset restores the world with the scenario's bodies in it
        self.cameras = Cameras(
            self.platform.bc, self.config, self.platform.arm_id, self.platform.arm_links["link6"]
        )

    # ---------------------------------------------------------------- pickling
    def __getstate__(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario,
            "seed": self._init_seed,
            "config": self.config,
            "cell": self.cell,
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["scenario"], state["seed"], state["config"], state["cell"])

    def scenario_spec(self) -> dict[str, Any]:
        """The scenario's name and parameters (JSON-serialisable), plus the cell if any.

        The cell is the current episode's (`cell`, `cell_values`: its grid values, `cell_drawn`:
        True when drawn from the cell stream, False when fixed by make_env or a reset option);
        before the first reset only a fixed cell is known.
        """
        spec = self.scenario.spec()
        cell = self.episode_cell if self.episode_cell is not None else self.cell
        if cell is not None:
            spec["cell"] = cell
            spec["cell_values"] = self.scenario.cells()[cell]
            spec["cell_drawn"] = self.cell is None
        return spec

    # ---------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is None and self._init_seed is not None:
            seed, self._init_seed = self._init_seed, None  # make_env's seed fixes the first episode
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"cell"}
        if unknown:
            raise UnknownNameError(f"reset: unknown option(s) {sorted(unknown)}; known: ['cell']")
        if "cell" in options:  # fixes the cell from now on; None goes back to drawing one
            if options["cell"] is not None:
                self.scenario._check_cell(options["cell"])
            self.cell = options["cell"]
        if self.platform.poisoned:  # restoreState cannot revive it (see Platform.poisoned)
            self.platform.close()
            self._build_bench()
        self.episode_seed = int(self.np_random.integers(2**31 - 1))
        rng, image_rng, cell_rng = (np.random.default_rng([self.episode_seed, k]) for k in range(3))
        cell = self.cell if self.cell is not None else self.scenario.draw_cell(cell_rng)
        start = self.scenario.reset(self.config, rng, image_rng, cell)
        self.episode_cell = cell
        self.platform.reset(
            start.arm_q, start.gripper, start.target_xy, start.target_yaw, start.target_velocity
        )
        q, g = self.platform.joint_targets, self.platform.gripper_target
        self._targets = [np.append(q, g)]
        self._step, self._hold, self._grasped, self._done = 0, 0.0, False, False
        self._lighting = self.scenario.lighting()
        return self._observe(), self._info(lost=False, outcome=None)

    def step(self, action):
        if self._done:
            raise RuntimeError("step() called after the episode ended; call reset()")
        a = self._check_action(action)
        q, g = self.platform.set_targets(a[:6], a[6])
        self._targets.append(np.append(q, g))
        t = self._step * self.config.control_dt
        self.scenario.before_step(self.platform, t)
        self.platform.step_physics(self.config.substeps)
        self._step += 1
        self._grasped = self.platform.update_grasp()
        speed = float(np.linalg.norm(self.platform.measured_velocity()[:2]))
        at_rest = self._grasped and speed < self.config.rest_speed
        self._hold = self._hold + self.config.control_dt if at_rest else 0.0
        lost = not self.platform.in_workspace()
        outcome = None
        terminated = lost
        if self._grasped and self.criteria.rested(self._hold):
            outcome = evaluate_episode(
                np.array(self._targets), self.config.control_dt, True, self._hold, self.criteria
            )
            terminated = True
        truncated = not terminated and self._step >= self.config.max_steps
        self._done = terminated or truncated
        return self._observe(), 0.0, terminated, truncated, self._info(lost, outcome)

    def close(self) -> None:
        if getattr(self, "platform", None) is not None:
            self.platform.close()
            self.platform = None

    # ---------------------------------------------------------------- helpers
    def _check_action(self, action: Any) -> np.ndarray:
        """The action as a (7,) float64 array; a ValueError naming the problem otherwise.

        Why raise rather than hold the last target: a NaN reaching PyBullet ruins the world for
        good (see `Platform.poisoned`), and a silent hold would hide the bug in a policy.
        """
        a = np.asarray(action, dtype=np.float64)
        shape = self.action_space.shape
        if a.shape != shape:
            raise ValueError(
                f"action must have shape {shape} (targets of {', '.join(JOINT_NAMES)}), "
                f"got shape {a.shape}"
            )
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            i = int(bad[0])
            more = f" (and {bad.size - 1} more non-finite element(s))" if bad.size > 1 else ""
            raise ValueError(
                f"action[{i}] ({JOINT_NAMES[i]}) is {a[i]}; actions must be finite{more}"
            )
        return a

    def _observe(self) -> dict[str, Any]:
        qpos, qvel, effort = self.platform.joint_state()
        space = self.observation_space
        t = self._step * self.config.control_dt
        self.scenario.before_render(self.platform, t)
        images = self.cameras.render(self._lighting)
        images = self.scenario.process_images(images, t, self)
        return {
            "images": images,
            "qpos": np.clip(qpos, space["qpos"].low, space["qpos"].high).astype(np.float32),
            "qvel": np.clip(qvel, -OBS_BOUND, OBS_BOUND).astype(np.float32),
            "effort": np.clip(effort, -OBS_BOUND, OBS_BOUND).astype(np.float32),
        }

    def _info(self, lost: bool, outcome: dict | None) -> dict[str, Any]:
        pl = self.platform
        vel = pl.measured_velocity()
        metrics = joint_metrics(np.array(self._targets), self.config.control_dt)
        return {
            "is_success": bool(outcome and outcome["is_success"]),
            "relaxed_success": bool(outcome and outcome["relaxed_success"]),
            "grasped": bool(self._grasped),
            "target_pose": pl.target_pose(),
            "target_velocity": vel,
            "target_speed": float(np.linalg.norm(vel[:2])),
            "grasp_features": pl.grasp_features(),
            "grasp_feature_names": list(FEATURE_LINKS),
            "ee_pose": pl.ee_pose(),
            "tcp_position": pl.tcp_position(),
            "time": self._step * self.config.control_dt,
            "step": self._step,
            "masd": metrics["masd"],
            "rms_jerk": metrics["rms_jerk"],
            "at_rest_seconds": self._hold,
            "target_lost": bool(lost),
            "episode_seed": self.episode_seed,
            "cell": self.episode_cell,
        }


def make_env(
    scenario: str,
    seed: int | None = None,
    config: SimConfig | None = None,
    **overrides: Any,
) -> CaptureEnv:
    """Build the env of a registered scenario.

    Args:
        scenario: a name in `sim.SCENARIOS`.
        seed: fixes the first episode (and so, through the env's generator, all later ones).
        config: bench settings (default `SimConfig()`).
        **overrides: SimConfig fields, the scenario's own parameters, or `cell` (grid scenarios).

    Raises:
        UnknownNameError (a KeyError and ValueError): unknown scenario, override or cell.
    """
    cls = get_scenario(scenario)
    config = config or SimConfig()
    cell = overrides.pop("cell", None)
    sim_fields = [f.name for f in dataclasses.fields(SimConfig)]
    param_fields = [f.name for f in dataclasses.fields(cls.Params)]
    unknown = sorted(set(overrides) - set(sim_fields) - set(param_fields))
    if unknown:
        raise UnknownNameError(
            f"make_env({scenario!r}): unknown override(s) {unknown}; valid: SimConfig fields "
            f"{sim_fields}, {scenario} parameters {param_fields}, and 'cell'"
        )
    sim_over = {k: _like(getattr(config, k), v) for k, v in overrides.items() if k in sim_fields}
    par_over = {k: v for k, v in overrides.items() if k in param_fields and k not in sim_fields}
    config = dataclasses.replace(config, **sim_over)
    params = dataclasses.replace(cls.Params(), **par_over)
    return CaptureEnv(cls(params), seed=seed, config=config, cell=cell)


def _like(old: Any, new: Any) -> Any:
    """Keep tuple-typed fields tuples when an override comes as a list."""
    return tuple(new) if isinstance(old, tuple) and isinstance(new, list) else new


__all__ = ["CaptureEnv", "make_env", "registered_scenarios"]
