"""When the gripper holds a grip fin: the grasp rule, as a pure function of contact data.

The rule a gripper engineer would sign (`GraspRule` holds its thresholds, one place for them). A
grasp of fin F holds when ALL of these are true:

1. Each pad (finger) touches F on a SIDE face: a contact's normal lies within `side_face_deg` of
   the fin's thickness axis (the fin's local y). Contacts on the fin's top or end faces do not
   count; pressing the fingertips onto the top edge is no grasp.
2. The pads press from opposite sides: the force-weighted contact normals of the two pads point
   within `oppose_deg` of opposite directions, and each along its own side of the gripper's
   closing axis (left pad +y, right pad -y of the gripper frame).
3. The fin lies between the pads along the closing axis: the fin's centre, projected on that
   axis, lies between the two pads' inner faces.
4. The opening is blocked by the fin: the measured opening is within `opening_tolerance` of the
   fin's thickness, and the command is closed past it by more than `squeeze_margin` (the gripper
   squeezes; a gripper that reached its command is not pressing).
5. Each pad squeezes with at least `min_squeeze` newtons (sum of its side-face normal forces).

Both pads must touch the same fin. `check_grasp` evaluates the rule on one instant's contacts and
returns a `GraspCheck` with the first condition that failed (for logs and tests).

Why these numbers (measured on the bench, `tests/sim/test_grasp.py`): the scripted expert's real
grasps give side-face normals within 1 degree of the fin's axis, opposite within 2 degrees, an
opening of 20.0 mm on the 20 mm fin, and 6-7 N per pad at first contact rising to about 10 N
(the finger motors' position loop at `FINGER_FORCE` 40 N saturates well below 40 N in PyBullet).
The thresholds leave wide margins around that: 30 / 20 degrees, 3 mm, 3 N.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.geometry import FIN_SIZE


@dataclass(frozen=True)
class GraspRule:
    """Thresholds of the grasp rule (see the module docstring)."""

    side_face_deg: float = 30.0  # contact normal within this of the fin's thickness axis
    oppose_deg: float = 20.0  # the two pads' normals within this of opposite
    min_squeeze: float = 3.0  # N per pad, on side faces
    fin_width: float = FIN_SIZE[1]  # m, the fin's thickness across the closing direction
    opening_tolerance: float = 0.003  # m, |measured opening - fin width|
    squeeze_margin: float = 1e-3  # m, command below the measured opening by more than this
    # The stabilising weld dissolves when the rule has failed for more than this many physics
    # ticks in a row (at 240 Hz: 50 ms; at 10 Hz control one step without the grasp releases).
    release_ticks: int = 12


@dataclass(frozen=True)
class PadContact:
    """One contact point between a finger pad and a fin, in world coordinates."""

    feature: int  # the fin's link index
    normal: np.ndarray  # (3,) unit normal on the fin, pointing from the fin toward the pad
    force: float  # N, normal force


@dataclass(frozen=True)
class FinFrame:
    """A fin's pose: rotation (3, 3, columns = its axes in world) and its centre (3,)."""

    rotation: np.ndarray
    centre: np.ndarray


@dataclass(frozen=True)
class GraspCheck:
    """Outcome of `check_grasp`: `ok`, the fin held (or None), the first failure, the forces."""

    ok: bool
    feature: int | None
    reason: str  # "" when ok
    squeeze: tuple[float, float]  # N on side faces, left and right pad
    opening: float  # m


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else v


def check_grasp(
    left: list[PadContact],
    right: list[PadContact],
    fins: dict[int, FinFrame],
    closing_axis: np.ndarray,
    gripper_origin: np.ndarray,
    finger_positions: tuple[float, float],
    command: float,
    rule: GraspRule | None = None,
) -> GraspCheck:
    """Evaluate the grasp rule on one instant's contacts.

    Args:
        left, right: contacts of the left / right pad with any fin (other bodies left out).
        fins: pose of every graspable fin, by link index.
        closing_axis: (3,) world direction in which the LEFT finger opens (the gripper's y axis);
            the right finger opens along its negative.
        gripper_origin: (3,) a point on the gripper's centre line (its base frame's origin).
        finger_positions: each finger's distance (m) from the centre line to its pad face.
        command: the commanded total opening (m).
        rule: thresholds (default `GraspRule()`).
    """
    rule = rule or GraspRule()
    y_g = _unit(np.asarray(closing_axis, float))
    opening = float(sum(finger_positions))
    cos_side = np.cos(np.deg2rad(rule.side_face_deg))

    def side_contacts(contacts: list[PadContact], feature: int) -> list[PadContact]:
        axis = fins[feature].rotation[:, 1]  # the fin's thickness axis in world
        return [c for c in contacts if c.feature == feature and abs(c.normal @ axis) >= cos_side]

    def result(ok: bool, feature: int | None, reason: str, forces=(0.0, 0.0)) -> GraspCheck:
        return GraspCheck(ok, feature, reason, (float(forces[0]), float(forces[1])), opening)

    touched = {c.feature for c in left} & {c.feature for c in right}
    touched &= set(fins)
    if not left or not right:
        return result(False, None, "a pad touches no fin")
    if not touched:
        return result(False, None, "the pads touch no common fin")
    best: GraspCheck | None = None
    for feature in sorted(touched):
        sides = side_contacts(left, feature), side_contacts(right, feature)
        forces = tuple(sum(c.force for c in s) for s in sides)
        check = _check_fin(
            feature,
            sides,
            forces,
            fins[feature],
            y_g,
            gripper_origin,
            finger_positions,
            command,
            opening,
            rule,
        )
        if check.ok:
            return check
        best = best or check
    return best


def _check_fin(
    feature: int,
    sides: tuple[list[PadContact], list[PadContact]],
    forces: tuple[float, float],
    fin: FinFrame,
    y_g: np.ndarray,
    gripper_origin: np.ndarray,
    finger_positions: tuple[float, float],
    command: float,
    opening: float,
    rule: GraspRule,
) -> GraspCheck:
    def fail(reason: str) -> GraspCheck:
        return GraspCheck(False, feature, reason, (float(forces[0]), float(forces[1])), opening)

    if not sides[0] or not sides[1]:
        return fail("a pad does not touch a side face of the fin")
    # force-weighted mean normal of each pad (all its side-face contacts)
    normals = [_unit(np.sum([c.force * c.normal for c in s], axis=0)) for s in sides]
    if not np.all(np.isfinite(normals)) or min(forces) <= 0.0:
        return fail("a pad carries no side-face force")
    cos_side = np.cos(np.deg2rad(rule.side_face_deg))
    if normals[0] @ normals[1] > -np.cos(np.deg2rad(rule.oppose_deg)):
        return fail("the pads do not press from opposite sides")
    # the left pad sits on the +y side of the fin, so the fin's normal there points along +y_g
    if normals[0] @ y_g < cos_side or normals[1] @ y_g > -cos_side:
        return fail("the pads do not press along the closing axis")
    s = float((fin.centre - np.asarray(gripper_origin, float)) @ y_g)
    q_left, q_right = finger_positions
    if not -q_right < s < q_left:
        return fail("the fin does not lie between the pads")
    if abs(opening - rule.fin_width) > rule.opening_tolerance:
        return fail(f"the opening ({opening * 1e3:.1f} mm) is not blocked by the fin")
    if command >= opening - rule.squeeze_margin:
        return fail("the gripper does not squeeze (command not closed past the opening)")
    if min(forces) < rule.min_squeeze:
        return fail(f"a pad squeezes less than {rule.min_squeeze} N")
    return GraspCheck(True, feature, "", (float(forces[0]), float(forces[1])), opening)
