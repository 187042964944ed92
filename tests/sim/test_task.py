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


# ---------------------------------------------------------------- what MASD depends on
def _jump(dt: float, seconds: float, h: float, at: float) -> np.ndarray:
    """(T,) samples every `dt` over `seconds` (both ends: T = seconds / dt + 1): 0, then h from
    time `at` on."""
    t = np.arange(round(seconds / dt) + 1) * dt
    return np.where(t >= at - 1e-9, h, 0.0)


def test_masd_scales_with_the_control_rate():
    """The same jitter weighs (30/10)^2 = 9 times more at 30 Hz than at 10 Hz.

    Exactly what scales how, for dt_10 = 1/10 and dt_30 = 1/30 s over the same D = 10 s:
    - one step jump of h in a still series: the second differences are +h and -h at the two
      samples around the jump and 0 elsewhere, at any rate. So its peak |d2| / dt^2 = h / dt^2
      scales by exactly (dt_10 / dt_30)^2 = 9, while MASD, the mean over the T - 2 samples,
      is 2 h / ((T - 2) dt^2) with T - 2 = D / dt - 1: 99 vs 299 samples, a ratio of
      9 * 99 / 299 = 2.98 (about 3: the spike is diluted over three times as many samples).
    - per-step jitter (the target zig-zags by +-s every control step, |d2| = 4 s at every sample):
      MASD = 4 s / dt^2 exactly, a ratio of exactly 9.
    - a smooth motion (constant acceleration a): MASD = a at both rates (ratio 1).
    """
    h, s, seconds = 0.01, 0.002, 10.0
    slow, fast = 1 / 10, 1 / 30
    q10, q30 = _jump(slow, seconds, h, 5.0), _jump(fast, seconds, h, 5.0)
    assert (len(q10), len(q30)) == (101, 301)

    def peak(q, dt):
        return np.abs(q[2:] - 2 * q[1:-1] + q[:-2]).max() / dt**2

    assert peak(q10, slow) == pytest.approx(h / slow**2, rel=1e-12)
    assert peak(q30, fast) / peak(q10, slow) == pytest.approx(9.0, rel=1e-9)
    assert masd(q10, slow)[0] == pytest.approx(2 * h / (99 * slow**2), rel=1e-12)
    assert masd(q30, fast)[0] == pytest.approx(2 * h / (299 * fast**2), rel=1e-12)
    assert masd(q30, fast)[0] / masd(q10, slow)[0] == pytest.approx(9 * 99 / 299, rel=1e-9)

    def zigzag(dt):
        return s * (-1.0) ** np.arange(round(seconds / dt) + 1)

    assert masd(zigzag(slow), slow)[0] == pytest.approx(4 * s / slow**2, rel=1e-12)
    assert masd(zigzag(fast), fast)[0] / masd(zigzag(slow), slow)[0] == pytest.approx(9.0)

    def smooth(dt):
        t = np.arange(round(seconds / dt) + 1) * dt
        return 0.5 * 0.3 * t**2

    assert masd(smooth(fast), fast)[0] == pytest.approx(masd(smooth(slow), slow)[0], rel=1e-6)


@pytest.mark.parametrize("mode", ["jump", "zigzag"])
def test_env_masd_scales_with_its_control_rate(mode):
    """The env's own info["masd"] at control_hz 10 vs 30 over the same 1 s of J1 targets.

    The executed targets are the initial pose (J1 = 0) and then one per step. A jump of h at
    0.5 s: MASD = 2 h / ((T - 2) dt^2) with T = 11 vs 31 samples; a zig-zag of +-s per step
    (from the second step on, the first step leaves the initial 0): 4 s / dt^2 on all but the
    first difference. Both in closed form, and only through the rate.
    """
    import sim

    h, s = np.float32(0.01), np.float32(0.002)
    got = {}
    for hz in (10, 30):
        env = sim.make_env("standard", seed=0, image_height=48, image_width=64, control_hz=hz)
        try:
            env.reset(seed=0)
            base = np.append(env.unwrapped.platform.joint_targets, 0.07).astype(np.float32)
            assert base[0] == 0.0
            for k in range(1, hz + 1):
                a = base.copy()
                if mode == "jump":
                    a[0] = h if k >= hz // 2 else 0.0
                else:
                    a[0] = s * (-1.0) ** k
                info = env.step(a)[-1]
            got[hz] = info["masd"]["j1"]
        finally:
            env.close()
    if mode == "jump":
        for hz, t in ((10, 11), (30, 31)):
            assert got[hz] == pytest.approx(2 * float(h) * hz**2 / (t - 2), rel=1e-6)
        assert got[30] / got[10] == pytest.approx(9 * 9 / 29, rel=1e-6)
    else:
        # T - 2 differences: the first (0, -s, s) is 3 s, every later one 4 s
        for hz in (10, 30):
            expect = (3 * float(s) + 4 * float(s) * (hz - 2)) / (hz - 1) * hz**2
            assert got[hz] == pytest.approx(expect, rel=1e-6)
        assert got[30] / got[10] == pytest.approx(9.0, rel=0.03)  # 9.18: the first is 3 s


def test_rollout_rows_name_the_rate_and_mixed_rates_do_not_average():
    from sim.rollout import EpisodeResult, summarize

    def result(hz: float) -> EpisodeResult:
        zeros = dict.fromkeys(("j1", "j2", "j3", "j4", "j5", "j6"), 0.0)
        return EpisodeResult(
            seed=0, cell=None, steps=1, sim_seconds=0.1, wall_seconds=0.1, success=False,
            relaxed_success=False, grasped=False, terminated=False, control_hz=hz,
            masd=zeros, rms_jerk=zeros, final_target_speed=0.0,
        )  # fmt: skip

    out = summarize([result(30.0), result(30.0)])
    assert out["control_hz"] == 30.0 and out["per_episode"][0]["control_hz"] == 30.0
    with pytest.raises(ValueError, match="different control rates"):
        summarize([result(10.0), result(30.0)])
