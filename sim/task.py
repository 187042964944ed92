"""What counts as success on the capture bench: grasp, rest, and smooth joint motion.

Pure numpy; the env, the expert and every evaluation reuse these (no second copy).

- MASD (mean absolute second difference) of joint j: mean over t of
  |q[t+1] - 2 q[t] + q[t-1]| / dt^2 over the EXECUTED JOINT TARGETS (rad/s^2).
- RMS jerk: sqrt(mean over t of ((q[t+2] - 3 q[t+1] + 3 q[t] - q[t-1]) / dt^3)^2) (rad/s^3).
- Strict success: grasped, target at rest (speed < rest_speed) for rest_hold_seconds, and the MASD
  of every joint in `masd_limits` (paper: J1 <= 0.178, J2 <= 0.255) within its limit.
  Relaxed success drops the MASD condition.
Series too short for a difference (fewer than 3 or 4 samples) give 0.

What MASD depends on: it is measured at the control rate (dt = 1 / control_hz), and the paper that
sets the limits gives no rate. A smooth motion (a physical acceleration a) reads a at any rate.
But jitter of the same size per step (the targets zig-zag by +-s every step: |d2| = 4 s at every
sample) reads 4 s / dt^2, so 30 Hz weighs it (30/10)^2 = 9 times more than 10 Hz. A single jump
of h in an otherwise still series gives |d2| = h at two samples: its peak h / dt^2 also scales 9x,
while the mean over the T-2 samples of a fixed duration D (T - 2 = D / dt - 1) is
2 h / ((T - 2) dt^2), about 3x. The same limits are therefore stricter at higher control rates;
every rollout row carries `control_hz` next to `masd` (tests/sim/test_task.py shows the scaling).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim.config import JOINT_NAMES

ARM_JOINT_NAMES = JOINT_NAMES[:6]


def _as_series(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        q = q[:, None]  # (T,) -> (T, 1)
    if q.ndim != 2:
        raise ValueError(f"expected joint series of shape (T, J), got {q.shape}")
    return q


def masd(q: np.ndarray, dt: float) -> np.ndarray:
    """(J,) mean absolute second difference / dt^2 of a (T, J) series."""
    q = _as_series(q)
    if len(q) < 3:
        return np.zeros(q.shape[1])
    d2 = q[2:] - 2 * q[1:-1] + q[:-2]  # (T-2, J)
    return np.abs(d2).mean(axis=0) / dt**2


def rms_jerk(q: np.ndarray, dt: float) -> np.ndarray:
    """(J,) root-mean-square third difference / dt^3 of a (T, J) series."""
    q = _as_series(q)
    if len(q) < 4:
        return np.zeros(q.shape[1])
    d3 = q[3:] - 3 * q[2:-1] + 3 * q[1:-2] - q[:-3]  # (T-3, J)
    return np.sqrt((d3**2).mean(axis=0)) / dt**3


def joint_metrics(q: np.ndarray, dt: float) -> dict[str, dict[str, float]]:
    """{"masd": {"j1": ..}, "rms_jerk": {..}} over the first six columns of `q` (T, >= 6)."""
    q = _as_series(q)[:, : len(ARM_JOINT_NAMES)]
    names = ARM_JOINT_NAMES[: q.shape[1]]
    return {
        "masd": {n: float(v) for n, v in zip(names, masd(q, dt), strict=True)},
        "rms_jerk": {n: float(v) for n, v in zip(names, rms_jerk(q, dt), strict=True)},
    }


@dataclass(frozen=True)
class SuccessCriteria:
    """Thresholds of success (from SimConfig: masd_limits, rest_speed, rest_hold_seconds)."""

    masd_limits: dict[str, float] = field(default_factory=lambda: {"j1": 0.178, "j2": 0.255})
    rest_speed: float = 0.001
    rest_hold_seconds: float = 1.0

    @classmethod
    def from_config(cls, config: Any) -> SuccessCriteria:
        return cls(dict(config.masd_limits), config.rest_speed, config.rest_hold_seconds)

    def masd_ok(self, masd_by_joint: dict[str, float]) -> bool:
        return all(masd_by_joint[j] <= lim for j, lim in self.masd_limits.items())

    def rested(self, at_rest_seconds: float) -> bool:
        # a small tolerance: the hold is counted in whole control steps
        return at_rest_seconds >= self.rest_hold_seconds - 1e-9


def rest_hold(speeds: np.ndarray, grasped: np.ndarray, dt: float, rest_speed: float) -> float:
    """Trailing seconds of a series during which the target was grasped and below rest_speed."""
    ok = (np.asarray(speeds) < rest_speed) & np.asarray(grasped, dtype=bool)
    n = 0
    for flag in ok[::-1]:
        if not flag:
            break
        n += 1
    return n * dt


def evaluate_episode(
    joint_targets: np.ndarray,
    dt: float,
    grasped: bool,
    at_rest_seconds: float,
    criteria: SuccessCriteria,
) -> dict[str, Any]:
    """Strict and relaxed success of an episode.

    Args:
        joint_targets: (T, >= 6) executed joint targets, the initial pose first.
        dt: control period (s).
        grasped: the target is held at the end.
        at_rest_seconds: how long it has been grasped and below rest_speed at the end.
        criteria: thresholds.

    Returns:
        {"is_success", "relaxed_success", "masd_ok", "masd", "rms_jerk"}.
    """
    m = joint_metrics(joint_targets, dt)
    relaxed = bool(grasped and criteria.rested(at_rest_seconds))
    masd_ok = criteria.masd_ok(m["masd"])
    return {
        "is_success": relaxed and masd_ok,
        "relaxed_success": relaxed,
        "masd_ok": masd_ok,
        "masd": m["masd"],
        "rms_jerk": m["rms_jerk"],
    }
