"""The platform's grasp bookkeeping: contacts -> the rule of `sim.grasp` -> the stabilising weld.

A mixin of `sim.platform.Platform` (it uses the platform's client, bodies, links and finger
joints): `grasp_check` evaluates the rule on the current contacts, `update_grasp` decides
`grasped` once per control step and forms / dissolves the weld (see the Platform docstring).
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from sim.geometry import FIN_SIZE
from sim.grasp import FinFrame, GraspCheck, PadContact, check_grasp

FINGER_FRICTION = 2.0  # friction of the finger pads (also what bounds the weld's force)


class GraspMixin:
    """Grasp methods of `Platform` (state: constraint_id, grasp_rule, last_grasp_check, ...)."""

    def pad_contacts(self) -> tuple[list[PadContact], list[PadContact]]:
        """Contacts of the left / right finger pad with the grip fins (last physics tick)."""
        out = []
        for f in ("finger_left", "finger_right"):
            pts = self.bc.getContactPoints(self.arm_id, self.target_id, self.arm_links[f])
            # c[4]: the fin's link, c[7]: normal on the fin pointing to the pad, c[9]: force
            out.append(
                [
                    PadContact(c[4], np.asarray(c[7], float), float(c[9]))
                    for c in pts
                    if c[4] in self.feature_ids
                ]
            )
        return out[0], out[1]

    def fin_frames(self) -> dict[int, FinFrame]:
        """Rotation and centre of every grip fin, by link index."""
        out = {}
        for link in self.feature_ids:
            pos, quat = self.link_pose(self.target_id, link)  # fin frame: centre of its base
            R = np.array(p.getMatrixFromQuaternion(quat.tolist())).reshape(3, 3)
            out[link] = FinFrame(R, pos + R[:, 2] * FIN_SIZE[2] / 2)
        return out

    def grasp_check(self) -> GraspCheck:
        """The grasp rule (`sim.grasp`) on the current contacts, opening and command."""
        left, right = self.pad_contacts()
        pos, quat = self.link_pose(self.arm_id, self.arm_links["gripper_base"])
        R = np.array(p.getMatrixFromQuaternion(quat.tolist())).reshape(3, 3)
        fingers = [s[0] for s in self.bc.getJointStates(self.arm_id, self.finger_ids)]
        return check_grasp(
            left,
            right,
            self.fin_frames(),
            R[:, 1],  # the left finger opens along the gripper's +y (assets/make_urdf.py)
            pos,
            (float(fingers[0]), float(fingers[1])),
            self.gripper_target,
            self.grasp_rule,
        )

    def squeezing(self) -> bool:
        """The gripper is commanded closed past its measured opening (it presses on something)."""
        opening = self.joint_state()[0][6]
        return self.gripper_target < opening - self.grasp_rule.squeeze_margin

    def update_grasp(self) -> bool:
        """Decide `grasped` after a control step, forming / dissolving the stabilising weld.

        Without a weld, `grasped` is the rule (`grasp_check`) now. The weld (if
        `SimConfig.grasp_constraint`) forms only when the rule holds; it dissolves at once when
        the command opens, and when the rule has failed for more than `GraspRule.release_ticks`
        physics ticks in a row (a pad lost contact, the fin slipped out). While it holds, the
        target is grasped.
        """
        check = self.grasp_check()
        self.last_grasp_check = check
        if self.constraint_id is not None:
            if not self.squeezing():
                self.release_grasp()
            elif check.ok:
                self._grasp_failed_ticks = 0
                self.bc.changeConstraint(self.constraint_id, maxForce=self.weld_force(check))
            else:
                self._grasp_failed_ticks += self._last_ticks
                if self._grasp_failed_ticks > self.grasp_rule.release_ticks:
                    self.release_grasp()
        elif check.ok and self.config.grasp_constraint:
            self._form_constraint(check.feature, self.weld_force(check))
        return check.ok or self.constraint_id is not None

    @staticmethod
    def weld_force(check: GraspCheck) -> float:
        """What the pads' friction can hold now (N): mu times the two pads' squeeze.

        The weld may never hold more than a friction grasp could (Coulomb: each pad transmits at
        most mu N tangentially), so a policy cannot yank the target harder than real pads allow.
        """
        return FINGER_FRICTION * float(sum(check.squeeze))

    def _form_constraint(self, feature_link: int, max_force: float) -> None:
        bc = self.bc
        g_link = self.arm_links["gripper_base"]
        gp, gq = self.link_pose(self.arm_id, g_link)
        fp, fq = self.link_pose(self.target_id, feature_link)
        # The feature's pose in the gripper frame: the constraint keeps the current relative pose.
        inv_p, inv_q = bc.invertTransform(gp.tolist(), gq.tolist())
        rel_p, rel_q = bc.multiplyTransforms(inv_p, inv_q, fp.tolist(), fq.tolist())
        com_g = bc.getDynamicsInfo(self.arm_id, g_link)[3]
        com_f = bc.getDynamicsInfo(self.target_id, feature_link)[3]
        # Constraint frames are given relative to each link's centre of mass.
        parent_pos = np.array(rel_p) - np.array(com_g)
        cid = bc.createConstraint(
            self.arm_id,
            g_link,
            self.target_id,
            feature_link,
            p.JOINT_FIXED,
            (0, 0, 0),
            parentFramePosition=parent_pos.tolist(),
            childFramePosition=(-np.array(com_f)).tolist(),
            parentFrameOrientation=rel_q,
            childFrameOrientation=(0, 0, 0, 1),
        )
        bc.changeConstraint(cid, maxForce=max_force)
        self.constraint_id = cid

    def release_grasp(self) -> None:
        if self.constraint_id is not None:
            self.bc.removeConstraint(self.constraint_id)
            self.constraint_id = None
        self._grasp_failed_ticks = 0
