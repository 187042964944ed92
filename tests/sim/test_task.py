"""Metrics and success on analytic joint trajectories."""

from __future__ import annotations

import numpy as np
import pytest

from sim.config import SimConfig
from sim.task import SuccessCriteria, evaluate_episode, joint_metrics, masd, rest_hold, rms_jerk

DT = 0.1


def test_masd_of_constant_acceleration_is_that_acceleration():
    t = np.arange(0, 5, DT)
    a = np.array([0.3, -1.2])
    q = 0.5 * t[:, None] ** 2 * a  # (T, 2)
    np.testing.assert_allclose(masd(q, DT), np.abs(a), rtol=1e-9)
    # a constant-acceleration curve has no jerk
    np.testing.assert_allclose(rms_jerk(q, DT), 0.0, atol=1e-6)


def test_masd_of_a_sine_is_its_mean_absolute_acceleration():
    # q = sin(w t) over whole periods: mean |q''| = w^2 * mean|sin| = w^2 * 2/pi (small dt)
    w, dt = 2.0, 1e-3
    t = np.arange(0, 2 * np.pi / w * 4, dt)
    got = masd(np.sin(w * t), dt)[0]
    assert got == pytest.approx(w**2 * 2 / np.pi, rel=1e-3)


def test_cubic_has_constant_jerk():
    t = np.arange(0, 3, DT)
    q = (t**3)[:, None] * np.array([1.0, -2.0]) / 6  # q''' = 1, -2
    np.testing.assert_allclose(rms_jerk(q, DT), [1.0, 2.0], rtol=1e-6)


def test_short_series_give_zero_and_joint_names():
    m = joint_metrics(np.zeros((2, 7)), DT)
    assert list(m["masd"]) == ["j1", "j2", "j3", "j4", "j5", "j6"]
    assert all(v == 0.0 for v in m["masd"].values())
    with pytest.raises(ValueError, match="shape"):
        masd(np.zeros((3, 2, 2)), DT)


def test_strict_and_relaxed_success():
    crit = SuccessCriteria.from_config(SimConfig())
    assert crit.masd_limits == {"j1": 0.178, "j2": 0.255}
    t = np.arange(0, 10, DT)
    smooth = np.zeros((len(t), 7))
    smooth[:, 0] = 0.5 * 0.1 * t**2  # MASD of J1 = 0.1 < 0.178
    rough = smooth.copy()
    rough[:, 1] = 0.5 * 0.3 * t**2  # MASD of J2 = 0.3 > 0.255
    ok = evaluate_episode(smooth, DT, grasped=True, at_rest_seconds=1.0, criteria=crit)
    assert ok["is_success"] and ok["relaxed_success"]
    bad = evaluate_episode(rough, DT, grasped=True, at_rest_seconds=1.0, criteria=crit)
    assert not bad["is_success"] and bad["relaxed_success"] and not bad["masd_ok"]
    loose = evaluate_episode(smooth, DT, grasped=True, at_rest_seconds=0.5, criteria=crit)
    assert not loose["relaxed_success"]
    dropped = evaluate_episode(smooth, DT, grasped=False, at_rest_seconds=2.0, criteria=crit)
    assert not dropped["relaxed_success"]


def test_rest_hold_counts_the_trailing_run():
    speeds = np.array([0.01, 0.0005, 0.002, 0.0005, 0.0001, 0.0])
    grasped = np.array([0, 1, 1, 1, 1, 1])
    assert rest_hold(speeds, grasped, DT, 0.001) == pytest.approx(0.3)
