"""Generate the URDFs of the capture bench from `sim.piper` (run: python -m sim.assets.make_urdf).

Writes, next to this script:
- `piper_x.urdf`: the PIPER_X arm authored from the modified-DH table. Each URDF joint origin is
  the constant part of the DH transform, RotX(alpha) TransX(a) TransZ(d) RotZ(offset) (TransZ and
  RotZ commute), and every joint turns about its child's z axis, so the URDF link frames are the
  DH frames of `sim.piper.forward_kinematics` exactly. A parallel gripper (two prismatic fingers,
  0-35 mm each, closing along the flange's y axis) sits on the flange.
- `stage.urdf`: the dual-axis stage (prismatic X, prismatic Y, free yaw bearing) carrying the
  workpiece: a body with two upright grip fins ("handle_left", "handle_right").

Masses and inertias (documented simplification): each link is a solid box of the listed mass;
the arm totals about 4.1 kg (PIPER's datasheet: about 4.2 kg). `python -m sim.assets.make_urdf`
prints the equivalent inertia about J1 and J2 with the arm stretched horizontally; the masses are
chosen so that it is about 0.45-0.5 kg m^2, the order the paper's MASD limits imply (REFERENCE.md:
0.56 about J1, 0.39 about J2).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from corract.data.atomic import write_text
from sim.geometry import (
    ARM_LINKS,
    ARM_URDF,
    BODY_MASS,
    BODY_SIZE,
    FIN_MASS,
    FIN_SIZE,
    FIN_Y,
    FINGER_FORCE,
    FINGER_MASS,
    FINGER_SIZE,
    FINGER_VELOCITY,
    GRIPPER_BASE,
    GRIPPER_MASS,
    JOINT_FORCE,
    MOUNT_Z,
    STAGE_URDF,
    STAGE_X,
    STAGE_Y,
    TCP_OFFSET,
)
from sim.piper import (
    DH_A,
    DH_ALPHA,
    DH_D,
    DH_THETA_OFFSET,
    FINGER_TRAVEL,
    JOINT_LOWER,
    JOINT_UPPER,
    JOINT_VELOCITY,
    dh_transform,
)

COLORS = {
    "base_link": "0.25 0.25 0.28 1",
    "link1": "0.85 0.85 0.88 1",
    "link2": "0.85 0.85 0.88 1",
    "link3": "0.25 0.25 0.28 1",
    "link4": "0.85 0.85 0.88 1",
    "link5": "0.25 0.25 0.28 1",
    "link6": "0.85 0.85 0.88 1",
    "gripper_base": "0.12 0.12 0.12 1",
    "finger": "0.45 0.45 0.5 1",
}


@dataclass(frozen=True)
class Box:
    size: tuple[float, float, float]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)


def _f(v: float) -> str:
    return f"{v:.6g}"


def _v(vals) -> str:
    return " ".join(_f(float(x)) for x in vals)


def rpy_from_matrix(R: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw of a rotation matrix (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    roll = np.arctan2(R[2, 1], R[2, 2])
    pitch = np.arctan2(-R[2, 0], np.hypot(R[2, 1], R[2, 2]))
    yaw = np.arctan2(R[1, 0], R[0, 0])
    return np.array([roll, pitch, yaw])


def box_inertia(mass: float, size) -> tuple[float, float, float]:
    x, y, z = size
    return (mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12, mass * (x * x + y * y) / 12)


def link_xml(name: str, mass: float, box: Box | None, color: str, collide: bool = True) -> str:
    """A link whose inertia is a solid box (or a small point mass when it has no shape)."""
    size = box.size if box else (0.01, 0.01, 0.01)
    xyz = box.xyz if box else (0.0, 0.0, 0.0)
    ixx, iyy, izz = box_inertia(mass, size)
    out = [f'  <link name="{name}">']
    out.append(
        f'    <inertial><origin xyz="{_v(xyz)}" rpy="0 0 0"/><mass value="{_f(mass)}"/>'
        f'<inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/>'
        "</inertial>"
    )
    if box:
        geom = f'<origin xyz="{_v(xyz)}" rpy="0 0 0"/><geometry><box size="{_v(size)}"/></geometry>'
        out.append(
            f'    <visual>{geom}<material name="{name}_mat"><color rgba="{color}"/>'
            "</material></visual>"
        )
        if collide:
            out.append(f"    <collision>{geom}</collision>")
    out.append("  </link>")
    return "\n".join(out)


def joint_xml(
    name: str,
    kind: str,
    parent: str,
    child: str,
    xyz,
    rpy,
    axis=(0, 0, 1),
    limit: tuple[float, float, float, float] | None = None,
    damping: float = 0.0,
) -> str:
    out = [f'  <joint name="{name}" type="{kind}">']
    out.append(f'    <parent link="{parent}"/><child link="{child}"/>')
    out.append(f'    <origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>')
    if kind != "fixed":
        out.append(f'    <axis xyz="{_v(axis)}"/>')
        out.append(f'    <dynamics damping="{_f(damping)}" friction="0"/>')
    if limit is not None:
        lo, hi, effort, vel = limit
        out.append(
            f'    <limit lower="{_f(lo)}" upper="{_f(hi)}" effort="{_f(effort)}" '
            f'velocity="{_f(vel)}"/>'
        )
    out.append("  </joint>")
    return "\n".join(out)


def arm_urdf() -> str:
    parts = ['<?xml version="1.0"?>', '<robot name="piper_x">']
    for name, (mass, size, xyz) in ARM_LINKS.items():
        parts.append(link_xml(name, mass, Box(size, xyz), COLORS[name]))
    links = list(ARM_LINKS)
    for i in range(6):
        # Constant part of the modified-DH transform of joint i+1; the joint angle is RotZ after it.
        T = dh_transform(DH_ALPHA[i], DH_A[i], DH_THETA_OFFSET[i], DH_D[i])
        parts.append(
            joint_xml(
                f"joint{i + 1}",
                "revolute",
                links[i],
                links[i + 1],
                T[:3, 3],
                rpy_from_matrix(T[:3, :3]),
                limit=(JOINT_LOWER[i], JOINT_UPPER[i], JOINT_FORCE[i], JOINT_VELOCITY[i]),
                damping=0.05,
            )
        )
    gx, gy, gz = GRIPPER_BASE
    parts.append(
        link_xml(
            "gripper_base", GRIPPER_MASS, Box((gx, gy, gz), (0, 0, gz / 2)), COLORS["gripper_base"]
        )
    )
    parts.append(joint_xml("gripper_mount", "fixed", "link6", "gripper_base", (0, 0, 0), (0, 0, 0)))
    # A visual-only point between the fingers: the tool centre point (grasp point).
    parts.append(link_xml("tcp", 0.001, None, ""))
    parts.append(
        joint_xml("tcp_mount", "fixed", "gripper_base", "tcp", (0, 0, TCP_OFFSET), (0, 0, 0))
    )
    fx, fy, fz = FINGER_SIZE
    for side, sign in (("left", 1.0), ("right", -1.0)):
        # Joint value: the finger's distance from the centre line, 0 closed .. FINGER_TRAVEL open.
        parts.append(
            link_xml(
                f"finger_{side}",
                FINGER_MASS,
                Box((fx, fy, fz), (0, sign * fy / 2, fz / 2)),
                COLORS["finger"],
            )
        )
        parts.append(
            joint_xml(
                f"finger_{side}_joint",
                "prismatic",
                "gripper_base",
                f"finger_{side}",
                (0, 0, gz),
                (0, 0, 0),
                axis=(0, sign, 0),
                limit=(0.0, FINGER_TRAVEL, FINGER_FORCE, FINGER_VELOCITY),
                damping=0.0,
            )
        )
    parts.append("</robot>")
    return "\n".join(parts) + "\n"


def stage_urdf() -> str:
    parts = ['<?xml version="1.0"?>', '<robot name="capture_stage">']
    # Rails: visual only (the stage never touches anything; the table carries the collisions).
    parts.append(
        link_xml(
            "stage_base",
            5.0,
            Box((0.9, 0.06, 0.006), (0.5, 0, -0.003 + 0.0005)),
            "0.2 0.2 0.22 1",
            collide=False,
        )
    )
    # Carriages: visual-only plates well below the workpiece; their inertia never matters because
    # the stage is velocity-driven with ample force (active compliance does the dynamics).
    parts.append(
        link_xml(
            "carriage_x",
            1.0,
            Box((0.08, 0.9, 0.004), (0, 0, 0.003)),
            "0.3 0.3 0.33 1",
            collide=False,
        )
    )
    parts.append(
        joint_xml(
            "stage_x",
            "prismatic",
            "stage_base",
            "carriage_x",
            (0, 0, 0),
            (0, 0, 0),
            (1, 0, 0),
            limit=(STAGE_X[0], STAGE_X[1], 1000.0, 1.0),
        )
    )
    parts.append(
        link_xml(
            "carriage_y",
            0.5,
            Box((0.05, 0.05, 0.01), (0, 0, 0.01)),
            "0.35 0.35 0.38 1",
            collide=False,
        )
    )
    parts.append(
        joint_xml(
            "stage_y",
            "prismatic",
            "carriage_x",
            "carriage_y",
            (0, 0, 0),
            (0, 0, 0),
            (0, 1, 0),
            limit=(STAGE_Y[0], STAGE_Y[1], 1000.0, 1.0),
        )
    )
    parts.append(link_xml("workpiece", BODY_MASS, Box(BODY_SIZE), "0.95 0.55 0.1 1"))
    # The free bearing: continuous yaw with (near) zero damping.
    parts.append(
        joint_xml("bearing", "continuous", "carriage_y", "workpiece", (0, 0, MOUNT_Z), (0, 0, 0))
    )
    top = BODY_SIZE[2] / 2
    for side, sign, color in (("left", 1.0, "0.15 0.35 0.9 1"), ("right", -1.0, "0.15 0.75 0.3 1")):
        parts.append(
            link_xml(f"handle_{side}", FIN_MASS, Box(FIN_SIZE, (0, 0, FIN_SIZE[2] / 2)), color)
        )
        parts.append(
            joint_xml(
                f"handle_{side}_mount",
                "fixed",
                "workpiece",
                f"handle_{side}",
                (0, sign * FIN_Y, top),
                (0, 0, 0),
            )
        )
    parts.append("</robot>")
    return "\n".join(parts) + "\n"


def equivalent_inertia() -> dict[str, float]:
    """Inertia (kg m^2) about J1 and J2 of the arm stretched horizontally at shoulder height.

    Every moving link is approximated by its box mass at its distance along the stretched chain.
    """
    # Distances (m) of each moving link's centre from the shoulder when stretched.
    l2, l4, l6 = DH_A[2], DH_D[3], DH_D[5]
    r = {
        "link1": 0.0,
        "link2": l2 / 2,
        "link3": l2 + l4 / 2,
        "link4": l2 + l4,
        "link5": l2 + l4 + 0.045,
        "link6": l2 + l4 + l6,
    }
    total = 0.0
    for name, dist in r.items():
        mass, size, _ = ARM_LINKS[name]
        own = mass * max(size) ** 2 / 12
        total += mass * dist**2 + own
    grip = GRIPPER_MASS + 2 * FINGER_MASS
    total += grip * (l2 + l4 + l6 + GRIPPER_BASE[2]) ** 2
    # About J1 the turret (link1) adds its own yaw inertia; about J2 it does not move.
    j1 = total + box_inertia(*ARM_LINKS["link1"][:2])[2]
    return {"j1": j1, "j2": total}


def urdf_texts() -> dict[Path, str]:
    """The generated URDFs by their path in the package (what `main` writes)."""
    return {ARM_URDF: arm_urdf(), STAGE_URDF: stage_urdf()}


def main() -> None:
    for path, text in urdf_texts().items():
        write_text(path, text)
        print(f"wrote {path}")
    arm_mass = sum(m for m, _, _ in ARM_LINKS.values()) + GRIPPER_MASS + 2 * FINGER_MASS
    print(f"arm mass {arm_mass:.2f} kg; workpiece {BODY_MASS + 2 * FIN_MASS:.2f} kg")
    print(
        "equivalent inertia, stretched (kg m^2):",
        {k: round(float(v), 3) for k, v in equivalent_inertia().items()},
    )


if __name__ == "__main__":
    main()
