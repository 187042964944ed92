"""Scripted expert: intercept the floating target, grasp one of its features, bring it to rest.

It reads the privileged state in `info` (never the images):
- the target's motion is predicted at constant velocity (`target_velocity`: vx, vy, yaw rate),
  re-estimated at every step;
- one grasp feature (`grasp_features`, row = x, y, z, yaw of the finger-closing direction) per
  episode: drawn at random from the episode seed (`feature_choice` "random": the demonstrations
  are multimodal, one fin or the other), or the one nearest the tool at the start ("nearest": a
  rule the images show, and one that stays true as the tool closes in on that fin);
- the gripper approaches from above: the tool's approach axis (flange z) points down and its
  closing axis (flange y) lies along the feature's closing direction; where the vertical grasp is
  out of reach (J5's limit) it leans about the closing axis (`max_tilt`), and of the two finger
  yaws (yaw, yaw + pi) it takes the one nearer the start pose. This posture is chosen once per
  episode (`reset`) for the predicted pre-grasp and grasp poses.

Motion is one joint-space reference that a `SmoothTracker` follows: at every step it re-plans a
minimum-jerk quintic from its own current position/velocity/acceleration to the inverse
kinematics of a reference tool pose (a future point of the plan below), so corrections bend the
trajectory without acceleration spikes. The plan, in episode time s:
  approach  [0, t_a)      the goal is the pre-grasp pose at t_a, `hover_height` above the feature
                          as predicted for t_a; t_a is the shortest duration whose quintic keeps
                          the J1/J2 peak accelerations under `accel_margin` x the MASD limits
  hover     [t_a, t_d)    follow the feature from above
  descend   [t_d, t_c)    min-jerk down onto the feature while following it
  close     [t_c, ...)    close the gripper while following: fast to just wider than the fin,
                          then a slow squeeze (the first pad to touch pushes the free target)
  brake     from grasp    once `info["grasped"]`, the tool's velocity decays smoothly to zero
                          over `brake_seconds` (the held target decelerates with it), then holds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.config import SimConfig
from sim.geometry import FIN_SIZE
from sim.kinematics import (
    SmoothTracker,
    duration_for_limits,
    joint_velocity,
    min_jerk_scalar,
    min_jerk_scalar_rate,
    solve_ik,
)
from sim.piper import GRIPPER_STROKE, JOINT_LOWER, JOINT_UPPER
from sim.platform import TOOL_FROM_FLANGE

FEATURE_CHOICES = ("random", "nearest")
FEATURE_WIDTH = FIN_SIZE[1]  # m, thickness of a grip fin across the closing direction


@dataclass(frozen=True)
class ExpertSettings:
    """Timing and geometry of the scripted plan (see the module docstring)."""

    accel_margin: float = 0.6  # approach peak |accel| of J1/J2 <= margin * MASD limit
    other_joint_accel: float = 0.8  # rad/s^2, peak accel allowed to J3..J6 on the approach
    min_approach_seconds: float = 4.0
    max_approach_seconds: float = 14.0
    hover_height: float = 0.06  # m above the grasp point before the descent
    hover_seconds: float = 1.0
    descend_seconds: float = 2.5
    close_seconds: float = 1.0  # fast part: open -> the feature's width plus `close_clearance`
    close_clearance: float = 0.006  # m per finger left when the fast part ends
    squeeze_seconds: float = 1.5  # slow part: onto the feature, so the pads touch it gently
    brake_seconds: float = 3.0
    horizon: float = 1.0  # s, look-ahead of the re-planning tracker
    # The fingers straddle an upright plate, so the gripper may lean about its closing axis;
    # that extends the reach where a vertical approach would need J5 beyond its limit.
    max_tilt: float = 0.9  # rad
    tilt_step: float = 0.15  # rad
    joint_margin: float = 0.04  # rad kept from every joint limit by the planned postures
    # which fin to take: "random" (drawn from the episode seed) or "nearest" (to the tool at the
    # start); either falls back to the other fin when the arm cannot reach its choice in time
    feature_choice: str = "random"

    def __post_init__(self) -> None:
        if self.feature_choice not in FEATURE_CHOICES:
            raise ValueError(
                f"feature_choice: expected one of {FEATURE_CHOICES}, got {self.feature_choice!r}"
            )


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def grasp_rotation(closing_yaw: float) -> np.ndarray:
    """Tool orientation for a top-down grasp: z (approach) down, y (closing) along the yaw."""
    y = np.array([np.cos(closing_yaw), np.sin(closing_yaw), 0.0])
    z = np.array([0.0, 0.0, -1.0])
    return np.column_stack([np.cross(y, z), y, z])


class ScriptedExpert:
    """Privileged-state interceptor. `reset(obs, info)` then `act(obs, info)` every step."""

    def __init__(
        self,
        config: SimConfig | None = None,
        seed: int | None = None,
        settings: ExpertSettings | None = None,
        *,
        tool: np.ndarray | None = None,
        gripper_open: float = GRIPPER_STROKE,
        gripper_closed: float = 0.0,
    ) -> None:
        self.config = config or SimConfig()
        self.settings = settings or ExpertSettings()
        self.seed = seed
        self.tool = np.asarray(TOOL_FROM_FLANGE if tool is None else tool, dtype=float)
        self.gripper_open, self.gripper_closed = float(gripper_open), float(gripper_closed)
        limits = np.full(6, self.settings.other_joint_accel)
        for j, lim in self.config.masd_limits.items():
            limits[int(j[1:]) - 1] = self.settings.accel_margin * lim
        self.accel_limits = limits
        self._rng = np.random.default_rng(seed)
        self.tracker: SmoothTracker | None = None

    @classmethod
    def from_env(cls, env, seed: int | None = None, settings: ExpertSettings | None = None):
        """An expert using the env's config and its gripper's action range."""
        base = env.unwrapped
        high, low = env.action_space.high, env.action_space.low
        return cls(
            base.config, seed, settings, gripper_open=float(high[6]), gripper_closed=float(low[6])
        )

    # ------------------------------------------------------------------ episode state
    def reset(self, obs: dict, info: dict, seed: int | None = None) -> None:
        """Start an episode: draw the grasp feature and time the approach."""
        if seed is not None:
            self.seed = seed
            self._rng = np.random.default_rng(seed)
        s = self.settings
        self.dt = self.config.control_dt
        self.t = 0.0
        q0 = np.asarray(obs["qpos"], dtype=float)[:6]
        self.tracker = SmoothTracker(q0)
        self.grasp_time: float | None = None
        self.brake_start: float | None = None
        self.brake_pose: tuple[np.ndarray, np.ndarray, float, float] | None = None
        self._q_guess = q0.copy()
        self._flip = 0.0  # 0 or pi: which of the two equivalent finger yaws the plan uses
        self._tilt = 0.0  # rad about the closing axis: leans the approach to extend the reach

        self.t_d = self.t_c = np.inf  # while timing the approach the plan stays at hover height
        feats = np.asarray(info["grasp_features"], dtype=float)
        order = self._rng.permutation(len(feats))
        if s.feature_choice == "nearest":
            tcp = np.asarray(info["tcp_position"], dtype=float)
            order = np.argsort(np.linalg.norm(feats[:, :3] - tcp, axis=1), kind="stable")
        self.feature, self.t_a = int(order[0]), None
        for k in order:  # the drawn feature, or the next one that the arm can reach in time
            self.feature = int(k)
            self.t_a = self._time_approach(q0, info)
            if self.t_a is not None:
                break
        if self.t_a is None:  # nothing reachable: aim at the drawn one at the latest time
            self.feature = int(order[0])
            self.t_a = s.max_approach_seconds
        self.t_d = self.t_a + s.hover_seconds
        self.t_c = self.t_d + s.descend_seconds

    def _posture_ik(
        self, s_time: float, info: dict, q_init: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """IK of the reference at s_time for the current posture, with joint-limit margin."""
        goal = self._reference_ik(s_time, info, q_init, seeds=True)
        if goal is None:
            return None
        margin = self.settings.joint_margin
        if np.any(goal[0] < JOINT_LOWER + margin) or np.any(goal[0] > JOINT_UPPER - margin):
            return None
        return goal

    def _choose_posture(self, t_a: float, q0: np.ndarray, info: dict):
        """The least tilted (flip, tilt) whose pre-grasp at t_a and grasp after the descent are
        both reachable with margin; among equals, the one closest to q0. None if none is."""
        st = self.settings
        t_grasp = t_a + st.hover_seconds + st.descend_seconds
        tilts = np.arange(0.0, st.max_tilt + 1e-9, st.tilt_step)
        for level in tilts:
            best = None
            for tilt in (level, -level) if level else (0.0,):
                for flip in (0.0, np.pi):
                    self._flip, self._tilt = flip, tilt
                    pre = self._posture_ik(t_a, info, q0)
                    if pre is None:
                        continue
                    self.t_d, self.t_c = t_a + st.hover_seconds, t_grasp
                    grasp = self._posture_ik(t_grasp, info, pre[0])
                    self.t_d = self.t_c = np.inf
                    if grasp is None:
                        continue
                    cost = float(np.abs(pre[0] - q0).sum())
                    if best is None or cost < best[0]:
                        best = (cost, flip, tilt, pre)
            if best is not None:
                return best[1:]
        return None

    def _time_approach(self, q0: np.ndarray, info: dict) -> float | None:
        """Shortest approach time that respects the accel limits and reaches the pre-grasp.

        Sets the posture (flip, tilt) as a side effect; None when no posture reaches in time.
        """
        st = self.settings
        t_a = st.min_approach_seconds
        for _ in range(6):  # fixed point: the goal depends on the time, the time on the goal
            choice = self._choose_posture(t_a, q0, info)
            if choice is None:  # not reachable yet: the target keeps coming closer
                t_a += 1.0
                if t_a > st.max_approach_seconds:
                    return None
                continue
            flip, tilt, (q, qd) = choice
            self._flip, self._tilt, self._q_guess = flip, tilt, q
            need = duration_for_limits(
                q0,
                q,
                self.accel_limits,
                v1=qd,
                t_min=st.min_approach_seconds,
                t_max=st.max_approach_seconds,
            )
            if need <= t_a + 0.05:  # the goal at t_a can be reached within t_a: done
                return t_a
            t_a = need  # only ever later
        return t_a if choice is not None else None

    # ------------------------------------------------------------------ reference tool pose
    def _feature_at(self, s_time: float, info: dict) -> tuple[np.ndarray, float, np.ndarray, float]:
        """Predicted grasp point, closing yaw, linear velocity and yaw rate at episode time s."""
        feat = np.asarray(info["grasp_features"], dtype=float)[self.feature]
        centre = np.asarray(info["target_pose"], dtype=float)[:3]
        vx, vy, wz = np.asarray(info["target_velocity"], dtype=float)
        tau = s_time - self.t
        R = _rot_z(wz * tau)
        v = np.array([vx, vy, 0.0])
        point = centre + v * tau + R @ (feat[:3] - centre)
        vel = v + np.cross([0.0, 0.0, wz], point - (centre + v * tau))
        return point, feat[3] + wz * tau + self._flip, vel, wz

    def _reference(self, s_time: float, info: dict) -> tuple[np.ndarray, np.ndarray]:
        """Tool pose (4x4) and twist (6,) the plan wants at episode time `s_time`."""
        st = self.settings
        if self.brake_pose is not None and s_time >= self.brake_start:
            p_b, v_b, yaw_b, w_b = self.brake_pose
            tau = min(s_time - self.brake_start, st.brake_seconds)
            # velocity v_b (1 - mj(u)), u = tau / T; the position is its exact integral
            u = tau / st.brake_seconds
            frac = u - (2.5 * u**4 - 3.0 * u**5 + u**6)  # integral of 1 - (10u^3 - 15u^4 + 6u^5)
            rate = 1.0 - min_jerk_scalar(u)
            point = p_b + v_b * st.brake_seconds * frac
            yaw = yaw_b + w_b * st.brake_seconds * frac
            vel, wz = v_b * rate, w_b * rate
        else:
            point, yaw, vel, wz = self._feature_at(s_time, info)
        u = (s_time - self.t_d) / st.descend_seconds
        height = st.hover_height * (1.0 - min_jerk_scalar(u))
        vz = -st.hover_height * min_jerk_scalar_rate(u) / st.descend_seconds
        T = np.eye(4)
        T[:3, :3] = grasp_rotation(yaw) @ _rot_y(self._tilt)
        T[:3, 3] = point + np.array([0.0, 0.0, height])
        twist = np.array([vel[0], vel[1], vel[2] + vz, 0.0, 0.0, wz])
        return T, twist

    def _reference_ik(
        self, s_time: float, info: dict, q_init: np.ndarray, seeds: bool = False
    ) -> tuple[np.ndarray, np.ndarray] | None:
        T, twist = self._reference(s_time, info)
        inits = [q_init]
        if seeds:  # cold start: also try a few elbow-up postures facing the goal
            yaw = np.arctan2(T[1, 3], T[0, 3])
            inits += [
                np.array([yaw, a, b, 0.0, c, 0.0])
                for a, b, c in ((1.2, -1.2, 0.9), (1.6, -1.0, 0.6))
            ]
        best = None
        for q_start in inits:
            res = solve_ik(T, q_start, self.tool)
            if res.converged and (
                best is None or np.abs(res.q - q_init).sum() < np.abs(best - q_init).sum()
            ):
                best = res.q
        if best is None:
            return None
        return best, joint_velocity(best, self.tool, twist)

    # ------------------------------------------------------------------ control
    def _gripper(self, t: float) -> float:
        """Opening at time t: fast min-jerk to just wider than the feature, then a slow squeeze.

        A free-floating target is pushed by whichever pad touches first; touching slowly keeps
        that push small.
        """
        st = self.settings
        near = min(self.gripper_open, FEATURE_WIDTH + 2 * st.close_clearance)
        u = (t - self.t_c) / st.close_seconds
        if u <= 1.0:
            return self.gripper_open + (near - self.gripper_open) * min_jerk_scalar(u)
        w = (t - self.t_c - st.close_seconds) / st.squeeze_seconds
        return near + (self.gripper_closed - near) * min_jerk_scalar(w)

    def act(self, obs: dict, info: dict) -> np.ndarray:
        """Absolute joint targets (7,): six joints, then the gripper."""
        if self.tracker is None:
            raise RuntimeError("ScriptedExpert.act called before reset(obs, info)")
        st = self.settings
        self.t = float(info.get("time", self.t))
        if self.grasp_time is None and info.get("grasped") and self.t >= self.t_c:
            self.grasp_time = self.t
            self.brake_start = self.t + st.horizon
            p, yaw, v, w = self._feature_at(self.brake_start, info)
            self.brake_pose = (p, v, yaw, w)
        s_end = max(self.t_a, self.t + st.horizon)
        goal = self._reference_ik(s_end, info, self._q_guess)
        if goal is None:  # out of reach for now: keep the last feasible goal
            goal = (self._q_guess, np.zeros(6))
        q_goal, qd_goal = goal
        self._q_guess = q_goal
        q = self.tracker.step(q_goal, qd_goal, s_end - self.t, self.dt)
        q = np.clip(q, JOINT_LOWER, JOINT_UPPER)
        grip = self._gripper(self.t + self.dt)
        self.t += self.dt
        return np.concatenate([q, [grip]]).astype(np.float32)
