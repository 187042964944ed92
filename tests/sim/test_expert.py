"""Kinematics, the min-jerk planner and the scripted expert."""

from __future__ import annotations

import numpy as np
import pytest

from sim.config import SimConfig
from sim.expert import ScriptedExpert
from sim.kinematics import (
    Quintic,
    SmoothTracker,
    duration_for_limits,
    jacobian,
    solve_ik,
    tool_pose,
)
from sim.piper import JOINT_LOWER, JOINT_UPPER
from sim.task import masd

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


# ---------------------------------------------------------------- the expert's plan (kinematic)
def _synthetic_info(t: float, centre: np.ndarray, yaw: float, v: np.ndarray) -> dict:
    """Privileged state of a workpiece with two fins at +-80 mm along its y axis."""
    feats = []
    for sign in (1.0, -1.0):
        p = centre + sign * 0.08 * np.array([-np.sin(yaw), np.cos(yaw), 0.0])
        feats.append([p[0], p[1], 0.11, yaw + np.pi / 2])
    return {
        "time": t,
        "grasp_features": np.array(feats),
        "target_pose": np.array([*centre, yaw]),
        "target_velocity": np.array([v[0], v[1], 0.0]),
        "grasped": False,
    }


def _kinematic_episode(
    seed: int, seconds: float = 16.0, turn_at: float | None = None
) -> tuple[ScriptedExpert, np.ndarray, list]:
    """Let the expert drive a perfectly tracking arm toward a constant-velocity target.

    With `turn_at` the target's velocity turns by 40 degrees and speeds up 1.3x at that time.
    """
    from sim.platform import HOME_Q

    rng = np.random.default_rng(seed)
    cfg = SimConfig(image_height=48, image_width=64)
    centre = np.array([rng.uniform(0.45, 0.55), rng.uniform(-0.08, 0.08), 0.05])
    heading = np.pi + rng.uniform(-0.35, 0.35)
    v = rng.uniform(0.006, 0.012) * np.array([np.cos(heading), np.sin(heading), 0.0])
    yaw = rng.uniform(-0.5, 0.5)
    expert = ScriptedExpert(cfg, seed=seed)
    info = _synthetic_info(0.0, centre, yaw, v)
    expert.reset({"qpos": np.append(HOME_Q, 0.07)}, info)
    targets, errors = [HOME_Q.copy()], []
    for k in range(round(seconds * cfg.control_hz)):
        action = expert.act({"qpos": np.append(targets[-1], 0.07)}, info)
        targets.append(action[:6].astype(float))
        if turn_at is not None and abs(k * cfg.control_dt - turn_at) < 1e-9:
            c, s = np.cos(0.7), np.sin(0.7)
            v = 1.3 * np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], 0.0])
        centre = centre + v * cfg.control_dt
        info = _synthetic_info((k + 1) * cfg.control_dt, centre, yaw, v)
        tcp = tool_pose(targets[-1], expert.tool)[:3, 3]
        errors.append(
            (info["time"], float(np.linalg.norm(tcp - info["grasp_features"][expert.feature][:3])))
        )
    return expert, np.array(targets), errors


@pytest.mark.parametrize(("seed", "turn_at"), [(0, None), (1, None), (2, None), (3, 5.0), (4, 8.5)])
def test_expert_plan_meets_the_feature_smoothly(seed: int, turn_at: float | None) -> None:
    # turn_at: the target manoeuvres mid-approach / mid-descent; re-planning must absorb it
    expert, q, errors = _kinematic_episode(seed, turn_at=turn_at)
    dt = expert.config.control_dt
    acc = np.abs(np.diff(q, n=2, axis=0)) / dt**2  # (T-2, 6) accelerations of the targets
    for j, lim in expert.config.masd_limits.items():
        i = int(j[1:]) - 1
        assert acc[:, i].max() <= expert.settings.accel_margin * lim * 1.15  # peak, with margin
        assert masd(q, dt)[i] < 0.5 * lim  # the expert's own MASD is well under the limit
    # when the gripper closes the grasp point is on the (moving) feature within 2 mm
    closing = [
        e for t, e in errors if expert.t_c <= t <= expert.t_c + expert.settings.close_seconds
    ]
    assert closing and max(closing) < 0.002


def test_expert_grasp_choice_is_seeded_and_multimodal() -> None:
    from sim.platform import HOME_Q

    info = _synthetic_info(0.0, np.array([0.5, 0.0, 0.05]), 0.0, np.array([-0.01, 0.0]))
    obs = {"qpos": np.append(HOME_Q, 0.07)}
    picks = []
    for seed in range(6):
        expert = ScriptedExpert(SimConfig(), seed=seed)
        expert.reset(obs, info)
        picks.append(expert.feature)
    assert set(picks) == {0, 1}  # both fins get chosen: multimodal demonstrations
    for seed in (picks.index(0), picks.index(1)):
        again = ScriptedExpert(SimConfig(), seed=99)
        again.reset(obs, info, seed=seed)  # reset(seed=...) re-seeds the choice
        assert again.feature == picks[seed]


def test_expert_nearest_choice_takes_the_fin_nearest_the_tool_whatever_the_seed() -> None:
    from sim.expert import ExpertSettings
    from sim.platform import HOME_Q

    info = _synthetic_info(0.0, np.array([0.5, 0.0, 0.05]), 0.0, np.array([-0.01, 0.0]))
    obs = {"qpos": np.append(HOME_Q, 0.07)}
    nearest = ExpertSettings(feature_choice="nearest")
    for fin in (0, 1):  # the tool starts a little toward one fin or the other
        info["tcp_position"] = info["grasp_features"][fin, :3] * [1.0, 0.3, 1.0] + [0, 0, 0.2]
        picks = set()
        for seed in range(6):  # seeds that draw both fins at random (test above)
            expert = ScriptedExpert(SimConfig(), seed=seed, settings=nearest)
            expert.reset(obs, info)
            picks.add(expert.feature)
        assert picks == {fin}
    with pytest.raises(ValueError, match="feature_choice"):
        ExpertSettings(feature_choice="left")


def test_expert_act_before_reset_is_an_error() -> None:
    with pytest.raises(RuntimeError, match="reset"):
        ScriptedExpert(SimConfig(), seed=0).act({}, {})


# ---------------------------------------------------------------- the expert on the bench
@pytest.mark.parametrize(
    ("scenario", "seed"),
    [("standard", 0), ("standard", 1), ("standard", 2), ("target_maneuver", 3), ("monte_carlo", 4)],
)
def test_expert_succeeds_strictly(scenario: str, seed: int) -> None:
    import sim
    from sim.rollout import run_episode

    cfg = SimConfig(image_height=48, image_width=64)
    env = sim.make_env(scenario, seed=seed, config=cfg)
    try:
        result = run_episode(env, ScriptedExpert.from_env(env, seed=seed), seed=seed)
    finally:
        env.close()
    assert result.success, result.row()
    for j, lim in cfg.masd_limits.items():
        assert result.masd[j] < 0.5 * lim  # well under the limit, not just under it
