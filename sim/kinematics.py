"""Kinematics and smooth planning for the scripted expert.

- Tool-point forward kinematics and the geometric Jacobian on top of `sim.piper`'s DH table
  (the URDF is authored to match it, so planning here and simulating there agree).
- Damped-least-squares inverse kinematics with joint limits.
- Minimum-jerk (quintic) segments between full states (position, velocity, acceleration), and a
  `SmoothTracker` that re-plans a quintic from its own current state on every call, so a changed
  goal bends the trajectory without a jump in position, velocity or acceleration.

Everything is in metres, radians and seconds; arrays of joints have shape (6,).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.piper import JOINT_LOWER, JOINT_UPPER, forward_kinematics

N_JOINTS = 6


def tool_frames(q: np.ndarray, tool: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Frames of links 1..6 and the tool frame (flange @ `tool`, 4x4) in the base frame."""
    frames = forward_kinematics(q)
    return frames, frames[-1] @ tool


def tool_pose(q: np.ndarray, tool: np.ndarray) -> np.ndarray:
    """4x4 pose of the tool point for joint angles `q` (6,)."""
    return tool_frames(q, tool)[1]


def jacobian(q: np.ndarray, tool: np.ndarray) -> np.ndarray:
    """Geometric Jacobian (6, 6) of the tool point: rows vx, vy, vz, wx, wy, wz.

    In modified DH the axis of joint i is the z axis of frame i, through frame i's origin.
    """
    frames, T = tool_frames(q, tool)
    F = np.stack(frames)  # (6, 4, 4)
    z, o = F[:, :3, 2], F[:, :3, 3]  # (6, 3) joint axes and their origins
    return np.concatenate([np.cross(z, T[:3, 3] - o).T, z.T])  # (6, 6)


def rotation_error(R_goal: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) that takes `R` to `R_goal` in the base frame (log of R_goal R^T)."""
    E = R_goal @ R.T
    cos = np.clip((np.trace(E) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    axis = np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    if angle < 1e-9:
        return 0.5 * axis
    if np.pi - angle < 1e-6:
        # near pi the antisymmetric part vanishes: take the axis from the symmetric part
        k = int(np.argmax(np.diag(E)))
        v = (E[:, k] + np.eye(3)[:, k]) / np.sqrt(2.0 * (1.0 + E[k, k]))
        return angle * v
    return angle * axis / (2.0 * np.sin(angle))


def pose_error(T_goal: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Twist-like error (6,): position difference, then rotation vector."""
    return np.concatenate([T_goal[:3, 3] - T[:3, 3], rotation_error(T_goal[:3, :3], T[:3, :3])])


@dataclass(frozen=True)
class IKResult:
    q: np.ndarray
    converged: bool
    position_error: float  # m
    rotation_error: float  # rad
    iterations: int


def solve_ik(
    T_goal: np.ndarray,
    q_init: np.ndarray,
    tool: np.ndarray,
    *,
    position_tol: float = 1e-6,
    rotation_tol: float = 1e-5,
    max_iter: int = 200,
    damping: float = 1e-3,
    max_step: float = 0.3,
    lower: np.ndarray = JOINT_LOWER,
    upper: np.ndarray = JOINT_UPPER,
) -> IKResult:
    """Damped least squares IK for a full 6-D tool pose, warm-started at `q_init`.

    The damping is scaled by the error so that far from the goal steps stay bounded and near it
    the solver converges like Gauss-Newton (tight convergence matters: IK noise enters the joint
    targets and, through second differences, the MASD). Joints are clamped to their limits.
    """
    q = np.clip(np.asarray(q_init, dtype=float).copy(), lower, upper)
    err = pose_error(T_goal, tool_pose(q, tool))
    it, best, stalled = 0, np.inf, 0
    for it in range(1, max_iter + 1):
        if np.linalg.norm(err[:3]) < position_tol and np.linalg.norm(err[3:]) < rotation_tol:
            it -= 1
            break
        # give up on a goal out of reach (or against a joint limit): the error stops falling
        size = float(np.linalg.norm(err))
        stalled = stalled + 1 if size > 0.999 * best else 0
        best = min(best, size)
        if stalled >= 8:
            break
        J = jacobian(q, tool)
        lam2 = (damping * (1.0 + 10.0 * np.linalg.norm(err))) ** 2
        dq = J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(6), err)
        scale = np.max(np.abs(dq)) / max_step
        if scale > 1.0:
            dq /= scale
        q = np.clip(q + dq, lower, upper)
        err = pose_error(T_goal, tool_pose(q, tool))
    pe, re = float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:]))
    return IKResult(q, pe < max(position_tol, 1e-5) and re < max(rotation_tol, 1e-4), pe, re, it)


def joint_velocity(q: np.ndarray, tool: np.ndarray, twist: np.ndarray) -> np.ndarray:
    """Joint velocity (6,) that produces the tool twist (6,) [v; w] at `q` (damped inverse)."""
    J = jacobian(q, tool)
    return J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(6), twist)


# ---------------------------------------------------------------- minimum-jerk (quintic) segments


@dataclass(frozen=True)
class Quintic:
    """Quintic polynomial per joint from state (p0, v0, a0) to (p1, v1, a1) over `duration`.

    With zero boundary velocities and accelerations it is the minimum-jerk trajectory; with
    general boundary states it is the minimum-jerk curve meeting them.
    """

    coeffs: np.ndarray  # (6, n): rows c0..c5 of p(t) = sum_k c_k t^k
    duration: float

    @classmethod
    def between(
        cls,
        p0: np.ndarray,
        v0: np.ndarray,
        a0: np.ndarray,
        p1: np.ndarray,
        v1: np.ndarray,
        a1: np.ndarray,
        duration: float,
    ) -> Quintic:
        if duration <= 0:
            raise ValueError(f"quintic duration must be positive, got {duration}")
        T = float(duration)
        p0, v0, a0, p1, v1, a1 = (
            np.atleast_1d(np.asarray(x, dtype=float)) for x in (p0, v0, a0, p1, v1, a1)
        )
        c0, c1, c2 = p0, v0, a0 / 2.0
        # remaining three coefficients from the end conditions (closed form)
        h = p1 - p0 - v0 * T - a0 * T**2 / 2.0
        dv = v1 - v0 - a0 * T
        da = a1 - a0
        c3 = (20 * h - 8 * dv * T + da * T**2) / (2 * T**3)
        c4 = (-30 * h + 14 * dv * T - 2 * da * T**2) / (2 * T**4)
        c5 = (12 * h - 6 * dv * T + da * T**2) / (2 * T**5)
        return cls(np.stack([c0, c1, c2, c3, c4, c5]), T)

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration at time `t` (clamped to [0, duration])."""
        t = min(max(float(t), 0.0), self.duration)
        c = self.coeffs
        p = c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5]))))
        v = c[1] + t * (2 * c[2] + t * (3 * c[3] + t * (4 * c[4] + t * 5 * c[5])))
        a = 2 * c[2] + t * (6 * c[3] + t * (12 * c[4] + t * 20 * c[5]))
        return p, v, a

    def peak_acceleration(self, samples: int = 64) -> np.ndarray:
        """Max |acceleration| per joint over the segment (dense sampling, ends included)."""
        ts = np.linspace(0.0, self.duration, samples)
        c = self.coeffs
        acc = 2 * c[2] + ts[:, None] * (
            6 * c[3] + ts[:, None] * (12 * c[4] + ts[:, None] * 20 * c[5])
        )
        return np.max(np.abs(acc), axis=0)  # (n,)


def min_jerk_scalar(s: float) -> float:
    """Rest-to-rest minimum-jerk blend 0 -> 1 for s in [0, 1] (clamped)."""
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def min_jerk_scalar_rate(s: float) -> float:
    """d/ds of `min_jerk_scalar` (zero outside [0, 1])."""
    if s <= 0.0 or s >= 1.0:
        return 0.0
    return 30.0 * s**2 * (1.0 - s) ** 2


def duration_for_limits(
    p0: np.ndarray,
    p1: np.ndarray,
    accel_limits: np.ndarray,
    *,
    v0: np.ndarray | None = None,
    v1: np.ndarray | None = None,
    t_min: float = 0.5,
    t_max: float = 30.0,
) -> float:
    """Shortest duration (to 1%) whose quintic keeps every |accel| <= its limit (inf: free).

    Peak acceleration falls monotonically with duration for rest-to-rest moves; with boundary
    velocities it does past a short transient, so a bisection between t_min and t_max is enough.
    """
    z = np.zeros_like(np.asarray(p0, dtype=float))
    v0 = z if v0 is None else v0
    v1 = z if v1 is None else v1

    def ok(T: float) -> bool:
        seg = Quintic.between(p0, v0, z, p1, v1, z, T)
        return bool(np.all(seg.peak_acceleration() <= accel_limits))

    if ok(t_min):
        return t_min
    if not ok(t_max):
        return t_max
    lo, hi = t_min, t_max
    while hi - lo > 0.01 * lo:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


class SmoothTracker:
    """Joint-space reference that moves along quintics re-planned from its own current state.

    Each `step(goal_q, goal_qd, horizon, dt)` plans a quintic from the current (q, qd, qdd) to
    (goal_q, goal_qd, 0) over `horizon` seconds and advances `dt` along it. Because every plan
    starts from the reference's own state, position, velocity and acceleration stay continuous
    across re-plans; a goal that moves at constant velocity is tracked without lag.
    """

    def __init__(self, q0: np.ndarray) -> None:
        self.q = np.asarray(q0, dtype=float).copy()
        self.qd = np.zeros_like(self.q)
        self.qdd = np.zeros_like(self.q)

    def step(
        self, goal_q: np.ndarray, goal_qd: np.ndarray, horizon: float, dt: float
    ) -> np.ndarray:
        seg = Quintic.between(
            self.q, self.qd, self.qdd, goal_q, goal_qd, np.zeros_like(self.q), max(horizon, dt)
        )
        self.q, self.qd, self.qdd = seg.evaluate(dt)
        return self.q.copy()
