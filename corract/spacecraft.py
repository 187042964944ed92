"""The spacecraft under the arm: joint acceleration limits from inertia and wheel torque.

The paper's model (its Sec. on the dynamic model): a 300 kg micro-satellite carries the PIPER_X
arm; reaction wheels of at most 0.1 N m hold its attitude. Joint j's motion pushes back on the
base with tau_react,j = I_eq,j(theta) * alpha_j, where I_eq,j is the equivalent moment of inertia
of the arm outboard of joint j "in a fully extended state" (the worst case). The largest joint
acceleration the wheels can compensate is alpha_max,j = tau_wheel / I_eq,j; the paper uses
alpha_max of J1 and J2 (0.178 and 0.255 rad/s^2) as the MASD thresholds of success.

Here I_eq,j(q) comes from the URDF's own masses and inertias (`sim/assets/piper_x.urdf`, parsed
below, no second copy of the geometry):

    I_eq,j(q) = sum_k a^T I_k a + m_k |perp(c_k - c_o)|^2  +  mu |perp(c_o - p_j)|^2

over the links k outboard of joint j (centre of mass c_k, inertia tensor I_k in world), with a
and p_j the joint's axis and a point on it, c_o the outboard centre of mass, perp() the part
perpendicular to the axis, and mu = m_o M / (m_o + M) the reduced mass of the outboard arm m_o
against everything else M (the base plus the inboard links). A free-floating base moves back as
the arm swings, which is what the reduced mass accounts for; with M -> infinity it is the
fixed-base inertia about the axis. Simplification (as the paper's "simplified dynamic model"):
the base's centre of mass is taken on the joint axis, and products of inertia of the base are
ignored. "Fully extended" is found, not assumed: the configuration within the joint limits that
maximises I_eq,j (a deterministic grid plus coordinate search over the outboard joints).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# The paper's published limits (rad/s^2), for comparison with what this arm model derives.
PAPER_ALPHA_MAX = {"joint1": 0.178, "joint2": 0.255}


@dataclass(frozen=True)
class SpacecraftConfig:
    """The satellite of the paper's model (params.yaml `spacecraft:`)."""

    base_mass: float = 300.0  # kg
    wheel_torque: float = 0.1  # N m, the reaction wheels' maximum
    joints: tuple[str, ...] = ("joint1", "joint2")  # the joints whose limits are derived

    def __post_init__(self) -> None:
        if self.base_mass <= 0 or self.wheel_torque <= 0:
            raise ValueError("base_mass and wheel_torque must be positive")
        if not self.joints:
            raise ValueError("joints: expected at least one joint name")


# ---------------------------------------------------------------------- URDF model
def _rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    x, y, z = axis
    c, s, C = np.cos(angle), np.sin(angle), 1 - np.cos(angle)
    return np.array(
        [
            [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
            [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
            [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
        ]
    )


def _vec(text: str | None, default: str = "0 0 0") -> np.ndarray:
    return np.array([float(v) for v in (text or default).split()])


@dataclass(frozen=True)
class Link:
    name: str
    mass: float
    com: np.ndarray  # (3,) centre of mass in the link frame
    inertia: np.ndarray  # (3, 3) about the centre of mass, in the link frame


@dataclass(frozen=True)
class Joint:
    name: str
    kind: str  # revolute, continuous, prismatic, fixed
    parent: str
    child: str
    origin: np.ndarray  # (4, 4) parent link frame -> joint frame
    axis: np.ndarray  # (3,) unit, in the joint frame
    lower: float
    upper: float


class ArmModel:
    """A URDF tree's links and joints, with forward kinematics and equivalent inertias."""

    def __init__(self, links: dict[str, Link], joints: list[Joint]) -> None:
        self.links, self.joints = links, joints
        self.by_name = {j.name: j for j in joints}
        children = {j.child for j in joints}
        roots = [n for n in links if n not in children]
        if len(roots) != 1:
            raise ValueError(f"URDF: expected one root link, found {roots}")
        self.root = roots[0]

    @classmethod
    def from_urdf(cls, source: str | Path) -> ArmModel:
        """Parse a URDF file (a path) or its XML text."""
        text = Path(source).read_text() if Path(str(source)).suffix == ".urdf" else str(source)
        root = ET.fromstring(text)
        links = {}
        for el in root.iter("link"):
            inertial = el.find("inertial")
            if inertial is None:
                links[el.get("name")] = Link(el.get("name"), 0.0, np.zeros(3), np.zeros((3, 3)))
                continue
            origin = inertial.find("origin")
            R = _rpy(*_vec(origin.get("rpy") if origin is not None else None))
            xyz = _vec(origin.get("xyz") if origin is not None else None)
            i = inertial.find("inertia").attrib
            tensor = np.array(
                [
                    [float(i["ixx"]), float(i.get("ixy", 0)), float(i.get("ixz", 0))],
                    [float(i.get("ixy", 0)), float(i["iyy"]), float(i.get("iyz", 0))],
                    [float(i.get("ixz", 0)), float(i.get("iyz", 0)), float(i["izz"])],
                ]
            )
            mass = float(inertial.find("mass").get("value"))
            links[el.get("name")] = Link(el.get("name"), mass, xyz, R @ tensor @ R.T)
        joints = []
        for el in root.iter("joint"):
            origin = el.find("origin")
            T = np.eye(4)
            if origin is not None:
                T[:3, :3] = _rpy(*_vec(origin.get("rpy")))
                T[:3, 3] = _vec(origin.get("xyz"))
            axis_el = el.find("axis")
            axis = _vec(axis_el.get("xyz") if axis_el is not None else None, "1 0 0")
            limit = el.find("limit")
            lo = float(limit.get("lower", -np.pi)) if limit is not None else -np.pi
            hi = float(limit.get("upper", np.pi)) if limit is not None else np.pi
            joints.append(
                Joint(
                    el.get("name"),
                    el.get("type"),
                    el.find("parent").get("link"),
                    el.find("child").get("link"),
                    T,
                    axis / np.linalg.norm(axis),
                    lo,
                    hi,
                )
            )
        return cls(links, joints)

    def frames(self, q: dict[str, float]) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """World frames (4x4) of every link and of every joint (before its motion) at `q`."""
        link_T = {self.root: np.eye(4)}
        joint_T = {}
        pending = list(self.joints)
        while pending:
            rest = []
            for j in pending:
                if j.parent not in link_T:
                    rest.append(j)
                    continue
                Tj = link_T[j.parent] @ j.origin
                motion = np.eye(4)
                value = float(q.get(j.name, 0.0))
                if j.kind in ("revolute", "continuous"):
                    motion[:3, :3] = _axis_angle(j.axis, value)
                elif j.kind == "prismatic":
                    motion[:3, 3] = j.axis * value
                joint_T[j.name] = Tj
                link_T[j.child] = Tj @ motion
            if len(rest) == len(pending):
                raise ValueError("URDF: joints do not form a tree from the root link")
            pending = rest
        return link_T, joint_T

    def outboard_links(self, joint: str) -> list[str]:
        """Links moved by `joint` (its child and everything below it)."""
        out, stack = [], [self.by_name[joint].child]
        while stack:
            name = stack.pop()
            out.append(name)
            stack += [j.child for j in self.joints if j.parent == name]
        return out

    def equivalent_inertia(self, joint: str, q: dict[str, float], base_mass: float) -> float:
        """I_eq (kg m^2) about `joint`'s axis at configuration `q` (see the module docstring)."""
        link_T, joint_T = self.frames(q)
        Tj = joint_T[joint]
        a = Tj[:3, :3] @ self.by_name[joint].axis
        p = Tj[:3, 3]
        out = self.outboard_links(joint)
        masses = np.array([self.links[n].mass for n in out])  # (K,)
        coms = np.array([link_T[n][:3, :3] @ self.links[n].com + link_T[n][:3, 3] for n in out])
        m_o = float(masses.sum())
        if m_o <= 0:
            return 0.0
        c_o = masses @ coms / m_o  # (3,)

        def perp2(v: np.ndarray) -> np.ndarray:  # squared distance from the axis direction
            v = np.atleast_2d(v)
            return np.sum((v - (v @ a)[:, None] * a) ** 2, axis=1)

        own = sum(
            a @ (link_T[n][:3, :3] @ self.links[n].inertia @ link_T[n][:3, :3].T) @ a for n in out
        )
        spread = float(masses @ perp2(coms - c_o))
        m_rest = base_mass + sum(self.links[n].mass for n in self.links if n not in out)
        mu = m_o * m_rest / (m_o + m_rest)
        return float(own + spread + mu * perp2(c_o - p)[0])

    def worst_case(
        self, joint: str, base_mass: float, grid: int = 9, sweeps: int = 4
    ) -> tuple[float, dict[str, float]]:
        """The largest I_eq about `joint` over the joint limits, and the configuration."""
        out = set(self.outboard_links(joint))
        # the joint's own angle does not change the inertia about its axis
        free = [j for j in self.joints if j.kind != "fixed" and j.child in out and j.name != joint]

        def value(q: dict[str, float]) -> float:
            return self.equivalent_inertia(joint, q, base_mass)

        mid = {j.name: float(np.clip(0.0, j.lower, j.upper)) for j in free}
        best_q, best = dict(mid), value(mid)
        # grid over the first two outboard joints (they place most of the mass) ...
        first = free[:2]
        axes = [np.linspace(j.lower, j.upper, grid) for j in first]
        combos = np.array(np.meshgrid(*axes)).reshape(len(first), -1).T if first else []
        for values in combos:
            q = {**mid, **{j.name: float(v) for j, v in zip(first, values, strict=True)}}
            v = value(q)
            if v > best:
                best, best_q = v, q
        # ... then coordinate search over all of them with shrinking steps
        for sweep in range(sweeps):
            for j in free:
                for v in np.linspace(j.lower, j.upper, grid * (sweep + 1)):
                    q = {**best_q, j.name: float(v)}
                    val = value(q)
                    if val > best:
                        best, best_q = val, q
        return best, best_q


def derive_limits(urdf: str | Path, config: SpacecraftConfig | None = None) -> dict[str, dict]:
    """Per joint: I_eq at the worst (fully extended) configuration and alpha_max = tau / I_eq."""
    config = config or SpacecraftConfig()
    model = ArmModel.from_urdf(urdf)
    out = {}
    for joint in config.joints:
        if joint not in model.by_name:
            raise ValueError(f"spacecraft.joints: {joint!r} is not a joint of {urdf}")
        inertia, q = model.worst_case(joint, config.base_mass)
        out[joint] = {
            "inertia": inertia,
            "alpha_max": config.wheel_torque / inertia,
            "worst_q": q,
        }
    return out


def reaction_torque(
    model: ArmModel,
    q: np.ndarray,
    dt: float,
    arm_joints: tuple[str, ...],
    joints: tuple[str, ...],
    base_mass: float,
) -> np.ndarray:
    """tau_react (T, len(joints)) = I_eq,j(q_t) * alpha_j,t along a joint series.

    Args:
        q: (T, len(arm_joints)) joint positions (rad), columns named by `arm_joints`.
        dt: sample period (s); alpha is the second difference over dt^2, as MASD uses; the first
            and last samples have none and get 0.
        joints: the joints whose reaction torque is wanted.
    """
    q = np.asarray(q, float)  # (T, J)
    alpha = np.zeros_like(q)
    if len(q) >= 3:
        alpha[1:-1] = (q[2:] - 2 * q[1:-1] + q[:-2]) / dt**2  # (T-2, J)
    cols = [list(arm_joints).index(j) for j in joints]
    tau = np.zeros((len(q), len(joints)))
    for t in range(len(q)):
        config = dict(zip(arm_joints, q[t], strict=True))
        for k, (joint, c) in enumerate(zip(joints, cols, strict=True)):
            tau[t, k] = model.equivalent_inertia(joint, config, base_mass) * alpha[t, c]
    return tau
