"""One bad action does not poison the bench.

A non-finite action is a ValueError naming the element, raised before anything changes; reset
restores every piece of state, so an episode after any sequence of bad or extreme actions equals
the same seed in a fresh env bit for bit; and a random-action fuzz over every scenario keeps the
observations finite and the target on the bench.

Why effort used to stay NaN through reset: a NaN target made the arm's joint state NaN, so
Bullet marked the arm's colliders DISABLE_SIMULATION ("Overflow in AABB"); that flag survives
restoreState and cannot be cleared for a multibody through PyBullet, and an island of disabled
colliders counts as asleep (unless a contact merges it with an active body), so the arm's motors
were never solved again (limp arm, the motor impulse, i.e. the effort, kept its NaN). Now
actions are checked, and a world that went non-finite anyway is rebuilt at reset
(`Platform.poisoned`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pybullet as p
import pytest

import sim
from bench.fuzz import MODES, fuzz_episode
from sim.config import JOINT_NAMES

SCENARIOS = sim.registered_scenarios()


def assert_same(a: Any, b: Any, where: str = "") -> None:
    """Bit-for-bit equality of observations / infos (nested dicts, lists, arrays, scalars)."""
    assert type(a) is type(b), f"{where}: {type(a)} vs {type(b)}"
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            assert_same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and np.array_equal(a, b), f"{where}: {a} vs {b}"
    else:
        assert a == b, f"{where}: {a} vs {b}"


def scripted(env, n: int = 12) -> list[np.ndarray]:
    """A fixed, seeded sequence of finite actions within the space."""
    rng = np.random.default_rng(123)
    return [rng.uniform(env.action_space.low, env.action_space.high) for _ in range(n)]


def episode(env, seed: int, actions: list[np.ndarray]) -> list[tuple[dict, dict]]:
    """(obs, info) of the reset and of every step until `actions` run out or the episode ends."""
    obs, info = env.reset(seed=seed)
    out = [(obs, info)]
    for a in actions:
        obs, _, terminated, truncated, info = env.step(a.astype(np.float32))
        out.append((obs, info))
        if terminated or truncated:
            break
    return out


def hold(env) -> np.ndarray:
    return np.append(env.unwrapped.platform.joint_targets, 0.07).astype(np.float32)


@pytest.mark.parametrize(
    ("index", "value", "message"),
    [
        (3, np.nan, r"action\[3\] \(j4\) is nan; actions must be finite$"),
        (6, np.inf, r"action\[6\] \(gripper\) is inf; actions must be finite$"),
        (0, -np.inf, r"action\[0\] \(j1\) is -inf; actions must be finite$"),
    ],
)
def test_a_non_finite_action_is_a_clear_error(env, index, value, message):
    env.reset(seed=0)
    a = hold(env)
    a[index] = value
    with pytest.raises(ValueError, match=message):
        env.step(a)
    assert JOINT_NAMES[index] in message


def test_several_non_finite_elements_name_the_first(env):
    env.reset(seed=0)
    a = hold(env)
    a[[1, 4, 5]] = np.nan
    with pytest.raises(ValueError, match=r"action\[1\] \(j2\) is nan.*and 2 more"):
        env.step(a)


@pytest.mark.parametrize("shape", [(6,), (8,), (1, 7), (7, 1), ()])
def test_a_wrong_shape_is_a_clear_error(env, shape):
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(7,\).*j1, j2.*got shape"):
        env.step(np.zeros(shape, dtype=np.float32))


def test_a_rejected_action_changes_nothing(smoke_env):
    """Catch the error, go on: the episode is the one that never saw the bad action."""
    e1, e2 = (smoke_env("target_maneuver", t_min=0.2, t_max=0.3) for _ in range(2))
    actions = scripted(e1, 8)
    e1.reset(seed=5)
    ref = episode(e2, 5, actions)
    for k, a in enumerate(actions):
        bad = a.astype(np.float32)
        bad[k % 7] = np.nan
        before = _state(e1)
        with pytest.raises(ValueError):
            e1.step(bad)
        assert_same(before, _state(e1), "state after a rejected action")
        obs, _, _, _, info = e1.step(a.astype(np.float32))
        assert_same(obs, ref[k + 1][0], f"obs {k}")
        assert_same(info, ref[k + 1][1], f"info {k}")


def _state(env) -> tuple:
    base = env.unwrapped
    pl = base.platform
    return (base._step, len(base._targets), pl.joint_state(), pl.joint_targets, pl.stage_velocity)


def test_the_platform_rejects_non_finite_targets(env):
    env.reset(seed=0)
    pl = env.unwrapped.platform
    q = pl.joint_targets.copy()
    bad = q.copy()
    bad[2] = np.nan
    with pytest.raises(ValueError, match="finite"):
        pl.set_targets(bad, 0.07)
    with pytest.raises(ValueError, match="finite"):
        pl.set_targets(q, np.inf)
    with pytest.raises(ValueError, match=r"shape \(6,\)"):
        pl.set_targets(q[:5], 0.07)
    np.testing.assert_array_equal(pl.joint_targets, q)
    pl.step_physics(24)
    assert np.isfinite(np.concatenate(pl.joint_state())).all() and not pl.poisoned


def _abuse(env, rng: np.random.Generator) -> None:
    """Out-of-range, far out-of-range, bang-bang and rejected NaN actions; a lock; a weld."""
    lo, hi = env.action_space.low, env.action_space.high
    pl = env.unwrapped.platform
    for k in range(30):
        kind = k % 4
        if kind == 0:
            a = rng.uniform(3 * lo - 2 * hi, 3 * hi - 2 * lo)  # 5x the range, clipped by the env
        elif kind == 1:
            a = np.where(rng.random(7) < 0.5, -1e30, 1e30)
        elif kind == 2:
            a = np.where(rng.random(7) < 0.5, lo, hi)
        else:
            a = rng.uniform(lo, hi)
            a[rng.integers(7)] = np.nan
            with pytest.raises(ValueError):
                env.step(a.astype(np.float32))
            continue
        obs, _, terminated, truncated, _ = env.step(a.astype(np.float32))
        assert all(np.isfinite(obs[key]).all() for key in ("qpos", "qvel", "effort"))
        if terminated or truncated:
            env.reset(seed=int(rng.integers(1000)))
    pl.stage_locked = True
    pl._form_constraint(pl.feature_ids[0], 10.0)  # a weld left over from a "grasp"
    pl.step_physics(5)


@pytest.mark.parametrize("name", SCENARIOS)
def test_reset_after_bad_actions_equals_a_fresh_env(name, smoke_env):
    used, fresh = smoke_env(name), smoke_env(name)
    used.reset(seed=99)
    _abuse(used, np.random.default_rng(0))
    actions = scripted(used)
    got = episode(used, 3, actions)
    pl = used.unwrapped.platform
    assert pl.constraint_id is None and not pl.stage_locked and not pl.poisoned
    ref = episode(fresh, 3, actions)
    assert len(got) == len(ref)
    for k, ((o1, i1), (o2, i2)) in enumerate(zip(got, ref, strict=True)):
        assert_same(o1, o2, f"step {k} obs")
        assert_same(i1, i2, f"step {k} info")


def test_a_poisoned_world_is_rebuilt_at_reset(smoke_env):
    """A NaN that reaches PyBullet anyway (here sent past the checks) ruins that world for good:
    restoring the saved state leaves the arm limp with a NaN effort; reset builds a new world."""
    used, fresh = smoke_env("standard"), smoke_env("standard")
    used.reset(seed=0)
    old = used.unwrapped.platform
    old.bc.setJointMotorControl2(
        old.arm_id, old.joint_ids[3], p.POSITION_CONTROL, targetPosition=float("nan"), force=8.0
    )
    old.step_physics(24)
    assert old.poisoned
    with pytest.raises(RuntimeError, match="build a new Platform"):
        old.reset(*_start(used))
    # What a plain restore did (the bug): finite positions again, but the motors are never
    # solved again (the arm's colliders stay DISABLE_SIMULATION): NaN effort, the arm sags.
    old.poisoned = False
    old.reset(*_start(used))
    old.step_physics(24)
    _, _, effort = old.joint_state()
    assert np.isnan(effort).all()
    old.poisoned = True
    actions = scripted(used)
    got = episode(used, 4, actions)
    assert used.unwrapped.platform is not old and not used.unwrapped.platform.poisoned
    assert used.unwrapped.cameras.bc is used.unwrapped.platform.bc
    for k, ((o1, i1), (o2, i2)) in enumerate(zip(got, episode(fresh, 4, actions), strict=True)):
        assert_same(o1, o2, f"step {k} obs")
        assert_same(i1, i2, f"step {k} info")


def _start(env) -> tuple:
    pl = env.unwrapped.platform
    return pl.joint_targets, 0.07, np.array([0.5, 0.0]), 0.0, np.zeros(2)


@pytest.mark.parametrize("name", SCENARIOS)
def test_fuzz_keeps_the_bench_sane(name, smoke_env):
    """Random actions of every mode (bench/fuzz.py): finite observations inside the space, the
    target on the bench, no exception but the ValueError of a non-finite action."""
    env = smoke_env(name, episode_seconds=3.0)
    for k, mode in enumerate(MODES):
        ep = fuzz_episode(env, mode, seed=1000 + k)
        assert ep["steps"] > 0
        assert ep["nonfinite_obs"] == 0 and ep["outside_space"] == 0, (mode, ep["first_problem"])
        assert ep["off_bench"] == 0, (mode, ep["first_problem"])
        assert (ep["rejected"] > 0) == (mode == "non_finite"), mode
