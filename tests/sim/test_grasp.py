"""The grasp rule (`sim.grasp`): real two-pad grasps hold, everything a real gripper would drop
does not. Physical probes stage the bench through `Platform`'s public methods; each probe also
records whether the previous rule (any two contacts of 0.5 N on one fin while squeezing) would
have called it a grasp, so the probes that matter are shown to be ones that rule got wrong."""

from __future__ import annotations

import numpy as np
import pytest

import sim
from sim.config import SimConfig
from sim.expert import ScriptedExpert, grasp_rotation
from sim.geometry import BODY_SIZE, FIN_SIZE, FINGER_FORCE, FINGER_SIZE, MOUNT_Z
from sim.grasp import FinFrame, GraspRule, PadContact, check_grasp
from sim.kinematics import solve_ik
from sim.platform import FINGER_FRICTION, TOOL_FROM_FLANGE, Platform

# The tool pointing down at about (0.315, 0, 0.100), closing along world +y (test_platform.py).
GRASP_Q = np.array([0.0, 1.73062929, -1.01738158, 0.0, 0.79406273, 0.0])
TOOL_XY = (0.315, 0.0)
FIN_TOP = MOUNT_Z + BODY_SIZE[2] / 2 + FIN_SIZE[2]  # world z of the fins' top edges
TIP_BELOW_TCP = 0.01  # the tool point sits 10 mm above the fingertips (make_urdf.TCP_OFFSET)


@pytest.fixture(scope="module")
def pl():
    platform = Platform(SimConfig())
    yield platform
    platform.close()


def _tool_q(z: float, closing_yaw: float) -> np.ndarray:
    """Joint angles with the tool point at (TOOL_XY, z), pointing down, closing along the yaw."""
    T = np.eye(4)
    T[:3, :3] = grasp_rotation(closing_yaw)
    T[:3, 3] = (*TOOL_XY, z)
    res = solve_ik(T, GRASP_Q, TOOL_FROM_FLANGE)
    assert res.converged
    return res.q


def _old_rule(pl: Platform) -> bool:
    """The rule this module replaced: both fingers touch one fin with >= 0.5 N, and squeeze."""
    touched = []
    for f in ("finger_left", "finger_right"):
        pts = pl.bc.getContactPoints(pl.arm_id, pl.target_id, pl.arm_links[f])
        touched.append({c[4] for c in pts if c[4] in pl.feature_ids and c[9] >= 0.5})
    return bool(touched[0] & touched[1]) and pl.squeezing()


def _stage(pl, q, opening, fin_offset, command, steps=30, locked=False) -> tuple[bool, bool]:
    """Arm at q (gripper at `opening`), the left fin's centre at the tool point + fin_offset (xy);
    command the gripper to `command` for `steps` control steps. Returns (new, old) rule: whether
    any step was called grasped."""
    pl.reset(q, opening, np.zeros(2), 0.0, np.zeros(2))
    fin = pl.fin_frames()[pl.feature_ids[0]].centre
    xy = pl.tcp_position()[:2] - (fin[:2] - pl.target_pose()[:2]) + np.asarray(fin_offset)
    pl.reset(q, opening, xy, 0.0, np.zeros(2))
    pl.stage_locked = locked
    new = old = False
    for _ in range(steps):
        pl.set_targets(q, command)
        pl.step_physics(pl.config.substeps)
        new |= pl.update_grasp()
        old |= _old_rule(pl)
    return new, old


def test_a_real_two_pad_grasp_holds_and_opening_releases(pl):
    new, _ = _stage(pl, GRASP_Q, 0.07, (0.0, 0.0), 0.0)
    assert new and pl.constraint_id is not None
    check = pl.last_grasp_check
    assert check.ok and check.feature == pl.stage_links["handle_left"]
    assert min(check.squeeze) >= pl.grasp_rule.min_squeeze
    assert check.opening == pytest.approx(FIN_SIZE[1], abs=1e-3)
    # the weld holds no more than the pads' friction could: mu x (left + right squeeze)
    max_force = pl.bc.getConstraintInfo(pl.constraint_id)[10]
    assert max_force == pytest.approx(FINGER_FRICTION * sum(check.squeeze), rel=1e-6)
    assert max_force < 2 * FINGER_FRICTION * FINGER_FORCE  # far below the motors' 40 N per pad
    pl.set_targets(GRASP_Q, 0.07)  # command open: the weld goes at once
    pl.step_physics(pl.config.substeps)
    assert not pl.update_grasp() and pl.constraint_id is None


@pytest.mark.parametrize(
    ("probe", "q", "opening", "offset", "locked", "old_rule_was_fooled"),
    [
        # fingertips pressing on the fin's top edge, the gripper nearly closed (10 mm)
        ("top edge, 10 mm", "top_y", 0.010, (0.0, 0.0), False, True),
        # the gripper turned 90 degrees at 50 mm, fingertips on the top edge
        ("top edge, turned, 50 mm", "top_x", 0.050, (0.0, 0.0), False, True),
        # turned 90 degrees beside the fin: both pads' sides on the same side face
        (
            "both pads on one face",
            "side_x",
            0.050,
            (0.0, FIN_SIZE[1] / 2 + FINGER_SIZE[0] / 2 - 0.001),
            True,
            True,
        ),
        # turned 90 degrees, the fin shifted along its length: a pad lands on its end face
        ("a pad on the end face", "side_x", 0.070, (0.03, 0.0), True, True),
        ("closing on air", "grasp", 0.070, (0.25, 0.0), False, False),
        # the fin off-centre: only the left pad reaches it
        ("one pad", "grasp", 0.070, (0.0, 0.022), True, False),
    ],
)
def test_probes_that_are_no_grasp(pl, probe, q, opening, offset, locked, old_rule_was_fooled):
    z_tip = FIN_TOP + TIP_BELOW_TCP - 0.002  # fingertips 2 mm into the top edge: pressing
    poses = {
        "top_y": _tool_q(z_tip, np.pi / 2),
        "top_x": _tool_q(z_tip, 0.0),
        "side_x": _tool_q(0.100, 0.0),
        "grasp": GRASP_Q,
    }
    new, old = _stage(pl, poses[q], opening, offset, 0.0, locked=locked)
    assert not new, f"{probe}: {pl.last_grasp_check}"
    assert pl.constraint_id is None
    assert old == old_rule_was_fooled  # the probe stages what it claims


def test_top_edge_press_is_no_success_through_the_env():
    env = sim.make_env("standard", seed=0, image_height=48, image_width=64)
    try:
        env.reset(seed=0)
        pl = env.unwrapped.platform
        q = _tool_q(FIN_TOP + TIP_BELOW_TCP - 0.002, np.pi / 2)
        pl.reset(q, 0.010, np.zeros(2), 0.0, np.zeros(2))
        fin = pl.fin_frames()[pl.feature_ids[0]].centre
        xy = pl.tcp_position()[:2] - (fin[:2] - pl.target_pose()[:2])
        pl.reset(q, 0.010, xy, 0.0, np.zeros(2))
        action = np.append(q, 0.0).astype(np.float32)
        for _ in range(50):  # 5 s: the old rule called this a success after 2.7 s
            _, _, terminated, truncated, info = env.step(action)
            assert not info["grasped"] and not info["is_success"] and not info["relaxed_success"]
            if terminated or truncated:
                break
    finally:
        env.close()


@pytest.mark.parametrize("control_hz", [10, 30])
def test_the_weld_dissolves_after_release_ticks_of_failed_rule(pl, monkeypatch, control_hz):
    new, _ = _stage(pl, GRASP_Q, 0.07, (0.0, 0.0), 0.0)
    assert new and pl.constraint_id is not None
    ticks = 240 // control_hz
    failed = check_grasp([], [], {}, np.array([0.0, 1.0, 0.0]), np.zeros(3), (0.0, 0.0), 0.0)
    monkeypatch.setattr(pl, "grasp_check", lambda: failed)  # a pad lost contact ...
    monkeypatch.setattr(pl, "squeezing", lambda: True)  # ... while the command stays closed
    steps = 0
    while pl.constraint_id is not None:
        pl.step_physics(ticks)
        grasped = pl.update_grasp()
        steps += 1
        assert grasped == (pl.constraint_id is not None)
    # released on the first step whose failed ticks exceed release_ticks (12): 24 > 12 at 10 Hz,
    # 8 + 8 = 16 > 12 at 30 Hz
    assert steps == pl.grasp_rule.release_ticks // ticks + 1


# ------------------------------------------------------------------ the rule on synthetic contacts
FIN = 7
FRAME = {FIN: FinFrame(np.eye(3), np.zeros(3))}  # fin axes = world axes; thickness along y
Y = np.array([0.0, 1.0, 0.0])


def _check(left_n, right_n, *, opening=0.02, command=0.0, force=8.0, fin_y=0.0, rule=None):
    left = [PadContact(FIN, np.asarray(left_n, float), force)] if left_n is not None else []
    right = [PadContact(FIN, np.asarray(right_n, float), force)] if right_n is not None else []
    frames = {FIN: FinFrame(np.eye(3), np.array([0.0, fin_y, 0.0]))}
    fingers = (opening / 2, opening / 2)
    return check_grasp(left, right, frames, Y, np.zeros(3), fingers, command, rule)


def test_rule_accepts_opposed_side_face_squeeze():
    assert _check(Y, -Y).ok
    tilt = np.deg2rad(15.0)  # within the side-face (30) and opposition (20) angles
    assert _check([0.0, np.cos(tilt), np.sin(tilt)], [0.0, -1.0, 0.0]).ok


@pytest.mark.parametrize(
    ("kwargs", "reason"),
    [
        ({"left_n": [0, 0, 1], "right_n": [0, 0, 1]}, "side face"),  # both on the top
        ({"left_n": [1, 0, 0], "right_n": -Y}, "side face"),  # left pad on the end face
        ({"left_n": Y, "right_n": Y}, "opposite"),  # both pads on one face
        ({"left_n": -Y, "right_n": Y}, "closing axis"),  # pads on the far sides: fin outside
        ({"left_n": Y, "right_n": None}, "touches no fin"),  # one pad
        ({"left_n": Y, "right_n": -Y, "fin_y": 0.03}, "between"),  # fin beside the pads
        ({"left_n": Y, "right_n": -Y, "opening": 0.012}, "blocked"),  # closed further
        ({"left_n": Y, "right_n": -Y, "command": 0.02}, "squeeze"),  # command reached
        ({"left_n": Y, "right_n": -Y, "force": 1.0}, "less than"),  # too weak
    ],
)
def test_rule_rejects(kwargs, reason):
    check = _check(**kwargs)
    assert not check.ok
    assert reason in check.reason


def test_rule_thresholds_are_the_rules():
    loose = GraspRule(min_squeeze=0.5)
    assert not _check(Y, -Y, force=1.0).ok and _check(Y, -Y, force=1.0, rule=loose).ok
    tilt = np.deg2rad(35.0)  # beyond the default 30 degrees
    n = [0.0, np.cos(tilt), np.sin(tilt)]
    assert not _check(n, -Y).ok
    assert _check(n, -Y, rule=GraspRule(side_face_deg=40.0, oppose_deg=40.0)).ok


def test_expert_grasps_satisfy_the_rule():
    env = sim.make_env("standard", seed=5, image_height=48, image_width=64)
    try:
        obs, info = env.reset(seed=5)
        expert = ScriptedExpert.from_env(env, 5)
        expert.reset(obs, info, seed=5)
        grasped_at = None
        for step in range(300):
            obs, _, terminated, truncated, info = env.step(expert.act(obs, info))
            if info["grasped"] and grasped_at is None:
                grasped_at = step
                assert env.unwrapped.platform.last_grasp_check.ok
            if terminated or truncated:
                break
        assert grasped_at is not None and info["is_success"]
    finally:
        env.close()
