"""The capture bench's geometry and motor limits: one place for the URDF generator and the runtime.

`sim/assets/make_urdf.py` writes the URDFs from these numbers (and `sim.piper`'s DH table);
`sim.platform`, `sim.expert`, `sim.grasp`, the scenarios and the evaluation read them here, so a
change is made once (then regenerate: `python -m sim.assets.make_urdf`; a test checks that the
committed URDFs equal what the generator writes).
"""

from __future__ import annotations

from pathlib import Path

from sim.piper import DH_A, DH_D

ASSETS_DIR = Path(__file__).resolve().parent / "assets"  # package data, not a user path
ARM_URDF = ASSETS_DIR / "piper_x.urdf"
STAGE_URDF = ASSETS_DIR / "stage.urdf"

# Motor force limits (N m for J1-J6, N per finger). PIPER's joint motors are rated around tens of
# N m at the shoulder and a few N m at the wrist; the stretched arm needs about 10 N m at J2.
JOINT_FORCE = (30.0, 40.0, 30.0, 8.0, 8.0, 5.0)
FINGER_FORCE = 40.0
FINGER_VELOCITY = 0.05  # m/s per finger (the gripper closes its 70 mm in 0.7 s)

# Gripper geometry (m), in the flange frame (z = approach, y = closing direction).
GRIPPER_BASE = (0.05, 0.11, 0.04)  # x, y, z extent of the gripper body on the flange
FINGER_SIZE = (0.022, 0.012, 0.05)  # x, y (thickness), z (length)
# The grasp point (between the finger pads, 10 mm short of the tips) along the flange's z axis.
TCP_OFFSET = GRIPPER_BASE[2] + FINGER_SIZE[2] - 0.01

# Workpiece geometry (m) in its own frame (the bearing's child frame, at the body centre).
BODY_SIZE = (0.16, 0.24, 0.06)
BODY_MASS = 2.0
FIN_SIZE = (0.07, 0.02, 0.05)  # the fingers close across the 20 mm thickness (workpiece y)
FIN_MASS = 0.2
FIN_Y = 0.08  # the two fins sit at y = +-FIN_Y
MOUNT_Z = 0.05  # height of the workpiece centre above the table top (z = 0)
# Stage travel (m) of the carriage joints, world frame; the env's workspace lies inside it.
STAGE_X = (0.05, 0.95)
STAGE_Y = (-0.45, 0.45)

# Arm link shapes: (mass kg, box size xyz, box centre xyz) in each DH link frame.
ARM_LINKS = {
    "base_link": (0.9, (0.10, 0.10, 0.10), (0.0, 0.0, 0.05)),
    "link1": (0.8, (0.08, 0.08, 0.05), (0.0, 0.0, -0.005)),
    "link2": (0.9, (0.32, 0.05, 0.05), (DH_A[2] / 2, 0.0, 0.0)),
    # link3 is the forearm: frame 4 (the wrist) sits at (a3, -d4, 0) in frame 3.
    "link3": (0.5, (0.045, 0.27, 0.045), (DH_A[3] / 2, -DH_D[3] / 2, 0.0)),
    "link4": (0.25, (0.05, 0.05, 0.05), (0.0, 0.0, 0.0)),
    # link5 carries the flange: frame 6 sits at (0, -d6, 0) in frame 5.
    "link5": (0.25, (0.045, 0.08, 0.045), (0.0, -0.045, 0.0)),
    "link6": (0.15, (0.05, 0.05, 0.02), (0.0, 0.0, -0.01)),
}
GRIPPER_MASS = 0.3
FINGER_MASS = 0.05
