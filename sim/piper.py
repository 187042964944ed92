"""PIPER_X kinematic facts: one place for the DH table, joint and velocity limits, gripper stroke.

Sources (see ../shared/REFERENCE.md): piper_sdk `kinematics/piper_fk.py` (modified DH, mm and rad),
piper_sdk `piper_param/piper_param_manager.py` (joint limits), Piper_ros_moveit URDF (velocities).
Everything here is in metres and radians.
"""

from __future__ import annotations

import numpy as np

# Modified (Craig) DH: T_i = RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(theta_i + offset_i) TransZ(d_i)
DH_A = np.array([0.0, 0.0, 0.28503, -0.02198, 0.0, 0.0])
DH_ALPHA = np.array([0.0, -np.pi / 2, 0.0, np.pi / 2, -np.pi / 2, np.pi / 2])
DH_D = np.array([0.123, 0.0, 0.0, 0.25075, 0.0, 0.091])
DH_THETA_OFFSET = np.deg2rad([0.0, -174.22, -100.78, 0.0, 0.0, 0.0])

JOINT_LOWER = np.array([-2.6179, 0.0, -2.967, -1.745, -1.22, -2.0944])
JOINT_UPPER = np.array([2.6179, 3.14, 0.0, 1.745, 1.22, 2.0944])
JOINT_VELOCITY = np.array([5.0, 5.0, 5.0, 5.0, 5.0, 3.0])  # rad/s

GRIPPER_STROKE = 0.070  # m, total opening of the small gripper
FINGER_TRAVEL = GRIPPER_STROKE / 2  # m, each prismatic finger moves 0 .. 35 mm


def dh_transform(alpha: float, a: float, theta: float, d: float) -> np.ndarray:
    """4x4 modified-DH link transform."""
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    return np.array(
        [
            [ct, -st, 0.0, a],
            [st * ca, ct * ca, -sa, -sa * d],
            [st * sa, ct * sa, ca, ca * d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def forward_kinematics(q: np.ndarray) -> list[np.ndarray]:
    """Frames of links 1..6 (flange) in the base frame for joint angles `q` (6,)."""
    q = np.asarray(q, dtype=float)
    T = np.eye(4)
    frames = []
    for i in range(6):
        T = T @ dh_transform(DH_ALPHA[i], DH_A[i], q[i] + DH_THETA_OFFSET[i], DH_D[i])
        frames.append(T.copy())
    return frames


def flange_pose(q: np.ndarray) -> np.ndarray:
    """4x4 pose of the flange (frame 6) in the base frame."""
    return forward_kinematics(q)[-1]
