"""Kinematics, the min-jerk planner and the scripted expert."""

from __future__ import annotations

import numpy as np
import pytest

from sim.kinematics import (
    Quintic,
    SmoothTracker,
    duration_for_limits,
    jacobian,
    solve_ik,
    tool_pose,
)
from sim.piper import JOINT_LOWER, JOINT_UPPER

TOOL = np.eye(4)
TOOL[2, 3] = 0.14  # a typical flange -> fingertip offset; the expert calibrates the real one
READY = np.array([0.0, 1.2, -1.0, 0.0, 0.8, 0.0])


def test_jacobian_matches_finite_differences() -> None:
    q = READY + 0.1
    J = jacobian(q, TOOL)
    eps = 1e-6
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = eps
        T1, T0 = tool_pose(q + dq, TOOL), tool_pose(q - dq, TOOL)
        np.testing.assert_allclose((T1[:3, 3] - T0[:3, 3]) / (2 * eps), J[:3, i], atol=1e-6)


def test_ik_reaches_random_reachable_poses_within_2mm() -> None:
    rng = np.random.default_rng(0)
    for _ in range(40):
        q_true = np.clip(READY + rng.uniform(-0.6, 0.6, 6), JOINT_LOWER, JOINT_UPPER)
        goal = tool_pose(q_true, TOOL)
        res = solve_ik(goal, READY, TOOL)
        reached = tool_pose(res.q, TOOL)
        assert res.converged
        assert np.linalg.norm(reached[:3, 3] - goal[:3, 3]) < 0.002
        assert np.all(res.q >= JOINT_LOWER) and np.all(res.q <= JOINT_UPPER)


def test_ik_reports_unreachable_pose() -> None:
    goal = np.eye(4)
    goal[:3, 3] = [2.0, 0.0, 0.3]  # far beyond the 0.63 m reach
    assert not solve_ik(goal, READY, TOOL).converged


def test_quintic_meets_boundary_states() -> None:
    rng = np.random.default_rng(1)
    p0, v0, a0, p1, v1, a1 = (rng.normal(size=3) for _ in range(6))
    seg = Quintic.between(p0, v0, a0, p1, v1, a1, 2.5)
    for got, want in zip(seg.evaluate(0.0), (p0, v0, a0), strict=True):
        np.testing.assert_allclose(got, want, atol=1e-12)
    for got, want in zip(seg.evaluate(2.5), (p1, v1, a1), strict=True):
        np.testing.assert_allclose(got, want, atol=1e-9)


def test_rest_to_rest_min_jerk_peak_acceleration_is_analytic() -> None:
    # p(t) = D (10 s^3 - 15 s^4 + 6 s^5): peak |a| = 10 D / (sqrt(3) T^2)
    D, T = np.array([1.0, -0.5]), 4.0
    seg = Quintic.between(np.zeros(2), np.zeros(2), np.zeros(2), D, np.zeros(2), np.zeros(2), T)
    np.testing.assert_allclose(
        seg.peak_acceleration(2001), 10 * np.abs(D) / (np.sqrt(3) * T**2), rtol=1e-4
    )


def test_duration_for_limits_respects_the_limits() -> None:
    p0, p1 = np.array([0.0, 0.0, 0.0]), np.array([0.8, 1.5, -2.0])
    limits = np.array([0.178, 0.255, np.inf]) * 0.7
    T = duration_for_limits(p0, p1, limits)
    z = np.zeros(3)
    peak = Quintic.between(p0, z, z, p1, z, z, T).peak_acceleration(2001)
    assert np.all(peak[:2] <= limits[:2] * 1.001)
    # and it is not wastefully long: 10% shorter breaks a limit
    peak_short = Quintic.between(p0, z, z, p1, z, z, 0.9 * T).peak_acceleration(2001)
    assert np.any(peak_short[:2] > limits[:2])


def _second_differences(goal_shift_step: int, restart_from_rest: bool) -> np.ndarray:
    dt = 0.1
    tr = SmoothTracker(np.zeros(2))
    goal, qs = np.array([1.0, -1.0]), []
    for k in range(60):
        if k == goal_shift_step:
            goal = goal + np.array([0.05, 0.03])  # a re-estimated goal mid-motion
            if restart_from_rest:  # what a naive re-plan does: forget the current velocity
                tr.qd[:] = 0.0
                tr.qdd[:] = 0.0
        qs.append(tr.step(goal, np.zeros(2), horizon=max(4.0 - k * dt, 2.0), dt=dt))
    return np.diff(np.array(qs), n=2, axis=0) / dt**2  # (T-2, 2) accelerations of the targets


def test_tracker_replans_keep_position_velocity_acceleration_continuous() -> None:
    smooth = _second_differences(25, restart_from_rest=False)
    naive = _second_differences(25, restart_from_rest=True)
    # accelerations of the executed targets change by a small amount per step across the re-plan
    # (step 25 lands at index 23 of the second differences)
    assert np.max(np.abs(np.diff(smooth, axis=0))[18:30]) < 0.08
    # and stay within the original plan's peak (0.38 rad/s^2 for 1 rad in 4 s)
    assert np.max(np.abs(smooth)) < 0.45
    # the naive re-plan produces the spike this design avoids
    assert np.max(np.abs(np.diff(naive, axis=0))[18:30]) > 1.0


def test_tracker_follows_a_constant_velocity_goal_without_lag() -> None:
    dt, v = 0.1, np.array([0.05, -0.02])
    tr = SmoothTracker(np.zeros(2))
    tr.qd = v.copy()
    for k in range(50):
        t_next = (k + 1) * dt
        q = tr.step(v * (t_next + 1.0), v, horizon=1.0 + dt, dt=dt)
        np.testing.assert_allclose(q, v * t_next, atol=1e-9)


@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_quintic_rejects_non_positive_duration(bad: float) -> None:
    z = np.zeros(1)
    with pytest.raises(ValueError, match="duration"):
        Quintic.between(z, z, z, z, z, z, bad)
