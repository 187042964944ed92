"""The bench's physics: URDF kinematics, compliance law, free glide, joint limits, rest.

The grasp rule has its own file, test_grasp.py."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from sim.config import SimConfig
from sim.piper import GRIPPER_STROKE, JOINT_LOWER, JOINT_UPPER, forward_kinematics
from sim.platform import FEATURE_LINKS, HOME_Q, TOOL_FROM_FLANGE, Platform

# A reachable pose with the tool pointing (almost) straight down, flange y along world +y:
# its tool point is at about (0.315, 0.0, 0.100).
GRASP_Q = np.array([0.0, 1.73062929, -1.01738158, 0.0, 0.79406273, 0.0])


@pytest.fixture(scope="module")
def platform():
    pl = Platform(SimConfig())
    yield pl
    pl.close()


def test_urdf_link_frames_match_forward_kinematics(platform):
    rng = np.random.default_rng(0)
    bc = platform.bc
    for _ in range(20):
        q = rng.uniform(JOINT_LOWER, JOINT_UPPER)
        for j, qi in zip(platform.joint_ids, q, strict=True):
            bc.resetJointState(platform.arm_id, j, qi)
        for i, F in enumerate(forward_kinematics(q)):
            pos, quat = platform.link_pose(platform.arm_id, platform.joint_ids[i])
            R = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
            assert np.abs(pos - F[:3, 3]).max() < 1e-3
            assert np.abs(R - F[:3, :3]).max() < 1e-3
        tcp = platform.tcp_position()
        np.testing.assert_allclose(tcp, (F @ TOOL_FROM_FLANGE)[:3, 3], atol=1e-3)


def test_target_mass_is_documented_range(platform):
    assert 2.0 <= platform.target_mass <= 3.0


@pytest.mark.parametrize("yaw", [0.0, 0.9])
def test_compliance_law_dv_equals_f_dt_over_m(platform, yaw):
    bc = platform.bc
    platform.reset(HOME_Q, GRIPPER_STROKE, np.array([0.5, 0.0]), yaw, np.array([-0.01, 0.0]))
    force, ticks = np.array([6.0, -3.0]), 48
    link = platform.stage_links["workpiece"]
    for _ in range(ticks):
        com = bc.getLinkState(platform.target_id, link)[0]
        bc.applyExternalForce(platform.target_id, link, (*force, 0.0), com, p.WORLD_FRAME)
        platform.step_physics(1)
    dv = platform.target_velocity()[:2] - np.array([-0.01, 0.0])
    expected = force * ticks * platform.dt / platform.target_mass
    np.testing.assert_allclose(dv, expected, rtol=0.05)


def test_free_glide_keeps_its_velocity(platform):
    v0 = np.array([-0.009, 0.004])
    platform.reset(HOME_Q, GRIPPER_STROKE, np.array([0.55, -0.05]), 0.3, v0)
    x0 = platform.stage_position()
    platform.step_physics(10 * SimConfig().physics_hz)  # 10 s, no rendering
    v = platform.target_velocity()[:2]
    assert np.linalg.norm(v - v0) / np.linalg.norm(v0) < 0.02
    # it really moved: positions follow the velocity (no teleporting, no stall)
    np.testing.assert_allclose(platform.stage_position() - x0, v0 * 10.0, rtol=0.02)


def test_joint_targets_are_clipped_and_limits_hold(platform):
    platform.reset(HOME_Q, GRIPPER_STROKE, np.array([0.6, 0.0]), 0.0, np.array([-0.006, 0.0]))
    q, g = platform.set_targets(JOINT_UPPER + 1.0, 1.0)
    np.testing.assert_allclose(q, JOINT_UPPER)
    assert g == GRIPPER_STROKE
    q, g = platform.set_targets(JOINT_LOWER - 1.0, -1.0)
    np.testing.assert_allclose(q, JOINT_LOWER)
    assert g == 0.0


def _place_fin_between_fingers(platform, locked: bool = False, dx: float = 0.0):
    """Arm at GRASP_Q (open); the left fin's grasp point at the tool point, shifted by dx."""
    platform.reset(GRASP_Q, GRIPPER_STROKE, np.zeros(2), 0.0, np.zeros(2))
    tcp = platform.tcp_position()
    fin = platform.grasp_features()[FEATURE_LINKS.index("handle_left")]
    centre = platform.target_pose()[:2]
    xy = tcp[:2] - (fin[:2] - centre) + np.array([dx, 0.0])
    platform.reset(GRASP_Q, GRIPPER_STROKE, xy, 0.0, np.zeros(2))
    platform.stage_locked = locked


def _close(platform, opening: float, steps: int = 30) -> bool:
    grasped = False
    for _ in range(steps):
        platform.set_targets(GRASP_Q, opening)
        platform.step_physics(SimConfig().substeps)
        grasped = platform.update_grasp()
    return grasped


def test_held_target_comes_to_rest():
    cfg = SimConfig()
    pl = Platform(cfg)
    try:
        _place_fin_between_fingers(pl)
        pl.reset(GRASP_Q, GRIPPER_STROKE, pl.target_pose()[:2], 0.0, np.array([-0.004, 0.002]))
        speeds = []
        for _ in range(30):  # 3 s: close, then hold the arm still
            pl.set_targets(GRASP_Q, 0.0)
            pl.step_physics(cfg.substeps)
            assert pl.in_workspace()
            speeds.append(np.linalg.norm(pl.target_velocity()[:2]))
        assert pl.update_grasp()
        assert max(speeds[-10:]) < cfg.rest_speed
    finally:
        pl.close()


def test_target_rebounds_from_a_hit_on_the_gripper():
    cfg = SimConfig()
    pl = Platform(cfg)
    try:
        pl.reset(GRASP_Q, 0.0, np.zeros(2), 0.0, np.zeros(2))
        tcp = pl.tcp_position()
        fin = pl.grasp_features()[0]
        offset = fin[:2] - pl.target_pose()[:2]
        # the fin's near end 2 cm beyond the closed fingers, in line with them; moving at them
        xy = tcp[:2] - offset + np.array([0.011 + 0.035 + 0.02, 0.0])
        v0 = np.array([-0.01, 0.0])
        pl.reset(GRASP_Q, 0.0, xy, 0.0, v0)
        for _ in range(40):  # 4 s: contact after about 2 s
            pl.set_targets(GRASP_Q, 0.0)
            pl.step_physics(cfg.substeps)
        vx, vy, w = pl.target_velocity()
        r = pl.grasp_features()[0][:2] - pl.target_pose()[:2]
        point_vx = vx - w * r[1]  # x velocity of the fin: v + w x r
        # the hit is off-centre, so the workpiece also spins: its fin stopped and bounced back
        assert point_vx > 0.0
        assert abs(w) > 0.01
        assert np.linalg.norm([vx, vy]) < np.linalg.norm(v0)  # momentum went into the arm
        assert pl.grasp_features()[0][0] > tcp[0]  # and it did not pass through the fingers
    finally:
        pl.close()


def test_measured_velocity_is_the_displacement_over_the_step(platform):
    v0 = np.array([-0.008, 0.003])
    platform.reset(HOME_Q, GRIPPER_STROKE, np.array([0.5, 0.02]), 0.0, v0)
    np.testing.assert_allclose(platform.measured_velocity()[:2], v0)  # before any tick
    x0 = platform.stage_position()
    ticks = SimConfig().substeps
    platform.step_physics(ticks)
    moved = (platform.stage_position() - x0) / (ticks * platform.dt)
    np.testing.assert_allclose(platform.measured_velocity()[:2], moved, atol=1e-9)
    np.testing.assert_allclose(moved, v0, rtol=1e-3)


def test_creating_a_platform_prints_nothing_on_stdout():
    import subprocess
    import sys

    code = (
        "from sim.config import SimConfig; from sim.platform import Platform; Platform(SimConfig())"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout == ""
