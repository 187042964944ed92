"""Spacecraft limits: equivalent inertia on a toy arm with a known answer, and the PIPER_X's."""

from __future__ import annotations

import numpy as np
import pytest

from corract.spacecraft import ArmModel, SpacecraftConfig, derive_limits, reaction_torque

M1, L1, M2, L2, LINK1 = 2.0, 0.2, 1.0, 0.15, 0.4  # masses (kg) at distances (m)


def _toy_urdf() -> str:
    """Two point masses on a horizontal arm: m1 at L1 from J1, m2 at L2 beyond J2 (at LINK1)."""

    def link(name: str, mass: float, x: float) -> str:
        return (
            f'<link name="{name}"><inertial><origin xyz="{x} 0 0"/><mass value="{mass}"/>'
            '<inertia ixx="0" iyy="0" izz="0"/></inertial></link>'
        )

    def joint(name: str, parent: str, child: str, x: float) -> str:
        return (
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{x} 0 0"/><axis xyz="0 0 1"/>'
            '<limit lower="-3.14" upper="3.14"/></joint>'
        )

    return (
        '<robot name="toy"><link name="base"/>'
        + link("a", M1, L1)
        + link("b", M2, L2)
        + joint("joint1", "base", "a", 0.0)
        + joint("joint2", "a", "b", LINK1)
        + "</robot>"
    )


def test_fixed_base_inertia_is_the_sum_of_m_r_squared():
    model = ArmModel.from_urdf(_toy_urdf())
    huge = 1e12  # a base that never moves
    i1 = model.equivalent_inertia("joint1", {"joint2": 0.0}, huge)
    assert i1 == pytest.approx(M1 * L1**2 + M2 * (LINK1 + L2) ** 2, rel=1e-9)
    assert model.equivalent_inertia("joint2", {}, huge) == pytest.approx(M2 * L2**2, rel=1e-9)
    # folded back, the outer mass is nearer the axis
    folded = model.equivalent_inertia("joint1", {"joint2": np.pi}, huge)
    assert folded == pytest.approx(M1 * L1**2 + M2 * (LINK1 - L2) ** 2, rel=1e-9)


def test_a_free_floating_base_gives_the_reduced_mass_answer():
    model = ArmModel.from_urdf(_toy_urdf())
    base = 3.0  # a light base moves back a lot
    m, r = np.array([M1, M2]), np.array([L1, LINK1 + L2])
    c = m @ r / m.sum()
    expected = m @ r**2 - m.sum() ** 2 * c**2 / (m.sum() + base)
    assert model.equivalent_inertia("joint1", {}, base) == pytest.approx(expected, rel=1e-9)


def test_worst_case_is_the_stretched_arm_and_limits_follow():
    urdf = _toy_urdf()
    limits = derive_limits(urdf, SpacecraftConfig(base_mass=1e12, wheel_torque=0.1))
    stretched = M1 * L1**2 + M2 * (LINK1 + L2) ** 2
    assert limits["joint1"]["inertia"] == pytest.approx(stretched, rel=1e-6)
    assert abs(limits["joint1"]["worst_q"]["joint2"]) < 0.05
    assert limits["joint1"]["alpha_max"] == pytest.approx(0.1 / stretched, rel=1e-6)


def test_reaction_torque_is_inertia_times_acceleration():
    model = ArmModel.from_urdf(_toy_urdf())
    dt, alpha = 0.1, 0.3
    t = np.arange(20) * dt
    q = np.stack([0.5 * alpha * t**2, np.zeros_like(t)], axis=1)  # (T, 2): J1 accelerates
    tau = reaction_torque(model, q, dt, ("joint1", "joint2"), ("joint1",), 1e12)
    stretched = M1 * L1**2 + M2 * (LINK1 + L2) ** 2
    np.testing.assert_allclose(tau[1:-1, 0], stretched * alpha, rtol=1e-9)
    assert tau[0, 0] == 0.0 and tau[-1, 0] == 0.0


def test_piper_limits_are_of_the_papers_order():
    limits = derive_limits("sim/assets/piper_x.urdf")
    # the paper derives 0.178 (J1) and 0.255 (J2) rad/s^2 for its arm; ours is another arm model
    for joint in ("joint1", "joint2"):
        assert 0.1 < limits[joint]["alpha_max"] < 0.4
        assert 0.3 < limits[joint]["inertia"] < 1.0


def test_unknown_joint_is_a_clear_error():
    with pytest.raises(ValueError, match="'joint9' is not a joint"):
        derive_limits(_toy_urdf(), SpacecraftConfig(joints=("joint9",)))
