"""CaptureEnv over every registered scenario: gymnasium checks, determinism, pickling, errors."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim
from sim.config import CAMERA_NAMES

SCENARIOS = sim.registered_scenarios()
SMOKE = {"image_height": 48, "image_width": 64}


def test_registry_holds_the_papers_scenarios():
    expected = {
        "standard",
        "low_light",
        "camera_occlusion",
        "target_occlusion",
        "target_maneuver",
        "monte_carlo",
        "grayscale",
    }
    assert expected <= set(SCENARIOS)
    assert set(sim.SCENARIOS) == set(SCENARIOS)


@pytest.mark.parametrize("name", SCENARIOS)
def test_check_env(name, smoke_env):
    env = smoke_env(name)
    try:
        check_env(env, skip_render_check=True)
        obs, info = env.reset(seed=1)
        assert set(obs["images"]) == set(CAMERA_NAMES)
        for img in obs["images"].values():
            assert img.shape == (SMOKE["image_height"], SMOKE["image_width"], 3)
            assert img.dtype == np.uint8
        assert info["grasp_features"].shape == (len(info["grasp_feature_names"]), 4)
        assert info["target_pose"].shape == (4,) and info["ee_pose"].shape == (7,)
        json.dumps(env.unwrapped.scenario_spec())
        assert env.unwrapped.scenario_spec()["name"] == name
    finally:
        env.close()


def _rollout(env, seed, steps=4):
    obs, _ = env.reset(seed=seed)
    frames = [obs]
    a = np.append(env.unwrapped.platform.joint_targets, 0.07).astype(np.float32)
    for _ in range(steps):
        a = a + np.float32(0.01)
        frames.append(env.step(a)[0])
    return frames


def _same(a, b):
    return all(np.array_equal(a["images"][c], b["images"][c]) for c in a["images"]) and all(
        np.array_equal(a[k], b[k]) for k in ("qpos", "qvel", "effort")
    )


@pytest.mark.parametrize("name", SCENARIOS)
def test_determinism_same_seed_same_observations(name, smoke_env):
    e1, e2 = smoke_env(name), smoke_env(name)
    try:
        r1, r2 = _rollout(e1, 7), _rollout(e2, 7)
        assert all(_same(a, b) for a, b in zip(r1, r2, strict=True))
        # and a reset of the same env repeats the episode
        assert all(_same(a, b) for a, b in zip(r1, _rollout(e1, 7), strict=True))
        assert not _same(r1[0], _rollout(e2, 8)[0])
    finally:
        e1.close()
        e2.close()


def test_make_env_seed_fixes_the_first_episode(smoke_env):
    e1, e2 = smoke_env(seed=3), smoke_env(seed=3)
    try:
        i1, i2 = e1.reset()[1], e2.reset()[1]
        np.testing.assert_array_equal(i1["target_pose"], i2["target_pose"])
    finally:
        e1.close()
        e2.close()


@pytest.mark.parametrize("name", SCENARIOS)
def test_pickle_recreates_an_equal_env(name, smoke_env):
    # a scenario parameter override must survive pickling too
    env = smoke_env(name, **({"t_min": 1.0} if name == "target_maneuver" else {}))
    clone = pickle.loads(pickle.dumps(env))
    try:
        assert clone.unwrapped.scenario_spec() == env.unwrapped.scenario_spec()
        assert clone.unwrapped.config == env.unwrapped.config
        assert clone.unwrapped.platform.client != env.unwrapped.platform.client
        assert all(_same(a, b) for a, b in zip(_rollout(env, 2), _rollout(clone, 2), strict=True))
    finally:
        env.close()
        clone.close()


def test_unknown_names_are_clear_errors():
    with pytest.raises(KeyError, match=r"unknown scenario 'nope'.*standard"):
        sim.make_env("nope")
    with pytest.raises(ValueError, match=r"unknown override.*'bogus'.*image_height"):
        sim.make_env("standard", bogus=1)
    with pytest.raises(ValueError, match="has no grid cells"):
        sim.make_env("standard", cell=0)
    with pytest.raises(ValueError, match=r"cell must be in 0\.\.24"):
        sim.make_env("monte_carlo", cell=99)


def test_overrides_reach_config_and_scenario(smoke_env):
    env = smoke_env("low_light", gain=3.0, control_hz=20)
    try:
        assert env.unwrapped.config.control_hz == 20 and env.unwrapped.config.substeps == 12
        assert env.unwrapped.scenario_spec()["params"]["gain"] == 3.0
    finally:
        env.close()


def test_action_is_clipped_to_the_limits(env):
    env.reset(seed=0)
    env.step(np.full(7, 100.0, dtype=np.float32))
    np.testing.assert_allclose(env.unwrapped._targets[-1], env.action_space.high, rtol=1e-6)


@pytest.mark.parametrize("name", ["monte_carlo", "grayscale"])
def test_grid_cells_select_the_start(name, smoke_env):
    env = smoke_env(name)
    try:
        cells = env.unwrapped.scenario.cells()
        assert len(cells) >= 4
        _, a = env.reset(seed=0, options={"cell": 0})
        _, b = env.reset(seed=0, options={"cell": len(cells) - 1})
        assert env.unwrapped.scenario_spec()["cell"] == len(cells) - 1
        if name == "monte_carlo":
            q_last = env.unwrapped._targets[0][:2]
            env.reset(seed=0, options={"cell": 0})
            dq = q_last - env.unwrapped._targets[0][:2]
            np.testing.assert_allclose(
                dq,
                [cells[-1]["dq1"] - cells[0]["dq1"], cells[-1]["dq2"] - cells[0]["dq2"]],
                atol=1e-6,
            )
            # the target's start does not depend on the arm's cell
            np.testing.assert_allclose(a["target_pose"], b["target_pose"])
        else:
            assert a["target_pose"][1] == pytest.approx(cells[0]["lateral_offset"])
            assert a["target_speed"] == pytest.approx(cells[0]["speed"], rel=1e-6)
            assert b["target_speed"] == pytest.approx(cells[-1]["speed"], rel=1e-6)
    finally:
        env.close()


def test_target_lost_terminates(env):
    env.reset(seed=0)
    env.unwrapped.platform.set_stage_velocity(np.array([-1.0, 0.0]))
    hold = env.unwrapped.platform.joint_targets
    a = np.append(hold, 0.07).astype(np.float32)
    for _ in range(10):
        _, _, terminated, _, info = env.step(a)
        if terminated:
            break
    assert terminated and info["target_lost"] and not info["is_success"]


def test_gray_images_are_gray(smoke_env):
    env = smoke_env("grayscale", cell=0)
    try:
        obs, _ = env.reset(seed=0)
        for img in obs["images"].values():
            assert np.array_equal(img[..., 0], img[..., 1])
            assert np.array_equal(img[..., 1], img[..., 2])
    finally:
        env.close()


def test_camera_blackout_happens(smoke_env):
    env = smoke_env("camera_occlusion", events=3, window_seconds=0.05, blackout_prob=1.0)
    env.reset(seed=0)
    obs = env.step(np.append(env.unwrapped.platform.joint_targets, 0.07).astype(np.float32))[0]
    assert any(not img.any() for img in obs["images"].values())


def test_maneuver_turns_the_velocity(smoke_env):
    env = smoke_env("target_maneuver", t_min=0.5, t_max=0.5)
    _, info = env.reset(seed=0)
    v0 = info["target_velocity"][:2]
    a = np.append(env.unwrapped.platform.joint_targets, 0.07).astype(np.float32)
    for _ in range(4):
        _, _, _, _, info = env.step(a)
    np.testing.assert_allclose(info["target_velocity"][:2], v0, atol=1e-6)  # before the event
    for _ in range(3):
        _, _, _, _, info = env.step(a)
    v1 = info["target_velocity"][:2]
    turn = np.degrees(np.arccos(v0 @ v1 / np.linalg.norm(v0) / np.linalg.norm(v1)))
    params = env.unwrapped.scenario.params
    assert params.min_turn_deg - 1e-6 <= turn <= params.max_turn_deg + 1e-6


def test_low_light_is_darker_and_noisy(smoke_env):
    dark, _ = smoke_env("low_light", gain=1.0).reset(seed=0)
    std, _ = smoke_env("standard").reset(seed=0)
    again, _ = smoke_env("low_light", gain=1.0).reset(seed=0)
    img, ref = dark["images"]["global_side"], std["images"]["global_side"]
    table = ref[-10:, :, :]  # the lit table fills the bottom rows
    assert img[-10:].mean() < 0.6 * table.mean()
    np.testing.assert_array_equal(img, again["images"]["global_side"])  # seeded noise
