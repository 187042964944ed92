"""Simulation settings: one place for camera names, rates, image sizes and success thresholds.

`sim` never imports `corract`; the learning side builds `SimConfig` from the `sim:` section of
params.yaml (after the profile is applied) and hands it to `sim.make_env(..., config=cfg)`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

# Names of the three cameras, in the order they are stacked in videos and token sequences.
CAMERA_NAMES: tuple[str, ...] = ("global_front", "global_side", "hand_eye")
JOINT_NAMES: tuple[str, ...] = ("j1", "j2", "j3", "j4", "j5", "j6", "gripper")


@dataclass(frozen=True)
class SimConfig:
    """Physics, rendering and task settings of the capture bench."""

    physics_hz: int = 240
    control_hz: int = 10
    image_height: int = 96
    image_width: int = 128
    episode_seconds: float = 30.0
    cameras: tuple[str, ...] = CAMERA_NAMES
    # Success thresholds (paper: MASD of J1 <= 0.178 rad/s^2, of J2 <= 0.255 rad/s^2; J3+ free).
    # MASD is taken over the executed targets at control_hz; the paper gives no rate. The same
    # per-step jitter reads control_hz^2 larger: 9x at 30 Hz (paper profile) vs 10 Hz, so the
    # same limits are stricter at higher rates (sim/task.py says what scales how).
    masd_limits: dict[str, float] = field(default_factory=lambda: {"j1": 0.178, "j2": 0.255})
    rest_speed: float = 0.001  # m/s: the target counts as at rest below this speed
    rest_hold_seconds: float = 1.0  # ... held for this long
    target_speed_range: tuple[float, float] = (0.006, 0.012)  # m/s, paper: 0.6-1.2 cm/s
    # Start region of the workpiece centre (m, world) and the cone of its initial heading: the
    # direction of motion is -x (toward the arm) turned by up to +-heading_cone_deg.
    target_start_x: tuple[float, float] = (0.45, 0.55)
    target_start_y: tuple[float, float] = (-0.08, 0.08)
    heading_cone_deg: float = 20.0
    target_yaw_range_deg: float = 30.0  # initial yaw of the workpiece: uniform in +-this
    # The target is lost (episode ends) when the stage leaves this box (m, world).
    workspace_x: tuple[float, float] = (0.15, 0.8)
    workspace_y: tuple[float, float] = (-0.3, 0.3)
    # Stabilise real two-finger grasps with a force-limited fixed constraint (see sim/platform.py).
    grasp_constraint: bool = True

    def __post_init__(self) -> None:
        if self.physics_hz <= 0 or self.control_hz <= 0:
            raise ValueError("physics_hz and control_hz must be positive")
        if self.physics_hz % self.control_hz:
            raise ValueError(
                f"physics_hz ({self.physics_hz}) must be a multiple of "
                f"control_hz ({self.control_hz})"
            )
        if self.image_height < 16 or self.image_width < 16:
            raise ValueError("image_height and image_width must be at least 16")
        if self.episode_seconds <= 0:
            raise ValueError("episode_seconds must be positive")
        unknown = set(self.cameras) - set(CAMERA_NAMES)
        if unknown or not self.cameras:
            raise ValueError(
                f"cameras must be a non-empty subset of {CAMERA_NAMES}, got {self.cameras}"
            )
        bad = set(self.masd_limits) - set(JOINT_NAMES[:6])
        if bad:
            raise ValueError(f"masd_limits keys must be joint names j1..j6, got {sorted(bad)}")
        lo, hi = self.target_speed_range
        if not 0 < lo <= hi:
            raise ValueError(f"target_speed_range must satisfy 0 < low <= high, got {lo}, {hi}")
        for name in ("target_start_x", "target_start_y", "workspace_x", "workspace_y"):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise ValueError(f"{name} must satisfy low <= high, got {lo}, {hi}")
        if not 0.0 <= self.heading_cone_deg <= 90.0:
            raise ValueError(f"heading_cone_deg must be in [0, 90], got {self.heading_cone_deg}")

    @property
    def control_dt(self) -> float:
        return 1.0 / self.control_hz

    @property
    def substeps(self) -> int:
        return self.physics_hz // self.control_hz

    @property
    def max_steps(self) -> int:
        return round(self.episode_seconds * self.control_hz)
