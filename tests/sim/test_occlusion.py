"""target_occlusion: 3-D occluders that hide the target a stated share of frames, never tracking it.

The held-arm episodes are run once for the module (`held`): the arm keeps its start pose, so the
hand-eye camera is held to the same range as the fixed ones (see sim/scenarios/occlusion.py).
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import sim
from sim.expert import ScriptedExpert
from sim.geometry import BODY_SIZE
from sim.scenarios.occlusion import HAND_EYE_APPROACH_HIDDEN, TargetOcclusionParams
from sim.scenarios.visibility import box_centre_in_view, inspect_target, target_visibility

SMOKE = {"image_height": 48, "image_width": 64}
FIXED = ("global_front", "global_side")
PARAMS = TargetOcclusionParams()
FRACTION_SEEDS = (0, 1, 2, 3)  # every frame inspected: the hidden fractions
CORRELATION_SEEDS = (*FRACTION_SEEDS, 4, 5, 6, 7)  # every `SAMPLE_EVERY`-th frame: correlations
SAMPLE_EVERY = 5


def _hold(env) -> np.ndarray:
    return np.append(env.unwrapped.platform.joint_targets, 0.07).astype(np.float32)


@pytest.fixture(scope="module")
def held():
    """Per seed: per-frame visible shares per camera, and (occluder, target, old panel) centres."""
    out = {}
    for seed in CORRELATION_SEEDS:
        env = sim.make_env("target_occlusion", seed=seed, **SMOKE)
        every = 1 if seed in FRACTION_SEEDS else SAMPLE_EVERY
        visible = {c: [] for c in env.unwrapped.cameras.names}
        centres = {c: [] for c in FIXED}
        _, info = env.reset()
        hold, step, done = _hold(env), 0, False
        while not done:
            if step % every == 0:
                views = inspect_target(env)
                for cam, view in views.items():
                    visible[cam].append(view.visible)
                for cam in FIXED if step % SAMPLE_EVERY == 0 else ():
                    v = views[cam]
                    old = box_centre_in_view(env, cam, info["target_pose"])
                    if v.occluder_centre is not None and v.target_centre is not None:
                        centres[cam].append((v.occluder_centre, v.target_centre, old))
            _, _, term, trunc, info = env.step(hold)
            step, done = step + 1, term or trunc
        env.close()
        out[seed] = {"visible": {c: np.array(v) for c, v in visible.items()}, "centres": centres}
    return out


def _hidden_fraction(visible: np.ndarray) -> float:
    seen = visible[np.isfinite(visible)]  # frames where the target is in view at all
    return float(np.mean(seen <= PARAMS.visible_limit))


def test_hidden_fraction_is_in_the_stated_range(held):
    lo, hi = PARAMS.hidden_fraction
    for seed in FRACTION_SEEDS:
        for cam, visible in held[seed]["visible"].items():
            assert np.isfinite(visible).mean() > 0.9, (seed, cam)  # the target is in view
            assert lo <= _hidden_fraction(visible) <= hi, (seed, cam, _hidden_fraction(visible))
            assert (visible == 0).any(), (seed, cam)  # fully hidden at times
            assert (visible > 0.9).any(), (seed, cam)  # and in plain view at others


def _correlations(pairs: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Pearson r of the u and of the v image coordinates of two point sets."""
    a, b = (np.array(x) for x in zip(*pairs, strict=True))  # (N, 2) each
    return np.array([np.corrcoef(a[:, i], b[:, i])[0, 1] for i in range(2)])


def test_occluder_image_position_is_uncorrelated_with_the_target(held):
    for cam in FIXED:
        samples = [s for seed in CORRELATION_SEEDS for s in held[seed]["centres"][cam]]
        assert len(samples) > 200, cam
        r = _correlations([(occ, tgt) for occ, tgt, _ in samples])
        assert np.all(np.abs(r) < 0.2), (cam, r)
        # the same statistic catches a panel that follows the target (the old design)
        old = [(o, tgt) for _, tgt, o in samples if o is not None]
        assert np.all(_correlations(old) > 0.9), cam


@pytest.mark.parametrize("seed", [0, 1])
def test_expert_succeeds_and_the_views_are_hidden(seed):
    env = sim.make_env("target_occlusion", seed=seed, **SMOKE)
    try:
        obs, info = env.reset()
        expert = ScriptedExpert.from_env(env, seed=seed)
        expert.reset(obs, info, seed=seed)
        visible = {c: [] for c in env.unwrapped.cameras.names}
        done = False
        while not done:
            for cam, v in target_visibility(env).items():
                visible[cam].append(v)
            obs, _, term, trunc, info = env.step(expert.act(obs, info))
            done = term or trunc
        assert info["is_success"]
        lo, hi = PARAMS.hidden_fraction
        for cam in FIXED:
            assert lo <= _hidden_fraction(np.array(visible[cam])) <= hi, cam
        # the hand-eye camera leaves its start view, and its panel, as the arm approaches
        lo, hi = HAND_EYE_APPROACH_HIDDEN
        assert lo <= _hidden_fraction(np.array(visible["hand_eye"])) <= hi
    finally:
        env.close()


def test_occluders_are_visual_only(smoke_env):
    env, clean = smoke_env("target_occlusion", seed=3), smoke_env("standard", seed=3)
    base = env.unwrapped
    bc, ids = base.platform.bc, base.scenario.occluder_ids
    assert len(ids) == len(base.config.cameras)
    for body in ids:
        assert bc.getCollisionShapeData(body, -1) == ()
        assert bc.getDynamicsInfo(body, -1)[0] == 0.0  # mass
        rgba = bc.getVisualShapeData(body)[0][7]
        assert rgba[2] > rgba[0]  # blue-grey, unlike the orange workpiece
    _, info = env.reset()
    _, info_clean = clean.reset()
    a = _hold(env)
    for _ in range(30):
        # panels right through the gripper and the workpiece during the step's physics
        bc.resetBasePositionAndOrientation(ids[0], tuple(info["tcp_position"]), (0, 0, 0, 1))
        bc.resetBasePositionAndOrientation(ids[1], tuple(info["target_pose"][:3]), (0, 0, 0, 1))
        a = a + np.float32(0.01)
        obs, *_, info = env.step(a)
        obs_clean, *_, info_clean = clean.step(a)
        assert all(bc.getContactPoints(bodyA=body) == () for body in ids)
        np.testing.assert_array_equal(obs["qpos"], obs_clean["qpos"])
        np.testing.assert_array_equal(info["target_pose"], info_clean["target_pose"])


def test_occluders_never_follow_the_target(smoke_env):
    e1, e2 = smoke_env("target_occlusion", seed=5), smoke_env("target_occlusion", seed=5)
    e1.reset()
    e2.reset()
    e2.unwrapped.platform.set_stage_velocity(np.array([-0.05, 0.04]))  # another path entirely
    a = _hold(e1)
    for _ in range(20):
        _, *_, i1 = e1.step(a)
        _, *_, i2 = e2.step(a)
        poses = [
            [e.unwrapped.platform.bc.getBasePositionAndOrientation(body) for body in ids]
            for e, ids in ((e, e.unwrapped.scenario.occluder_ids) for e in (e1, e2))
        ]
        assert poses[0] == poses[1]
    assert np.abs(i1["target_pose"][:2] - i2["target_pose"][:2]).max() > 0.05


def test_an_occluded_frame_hides_what_standard_shows(smoke_env):
    env, clean = smoke_env("target_occlusion", seed=0), smoke_env("standard", seed=0)
    env.reset()
    clean.reset()
    a = _hold(env)
    for _ in range(100):
        obs, *_, info = env.step(a)
        obs_clean, *_ = clean.step(a)
        hidden = [c for c, v in target_visibility(env).items() if c in FIXED and v == 0]
        if hidden:
            break
    assert hidden, "no fully hidden frame in 10 s"
    cam = hidden[0]
    top = info["target_pose"][:3] + np.array((0.0, 0.0, BODY_SIZE[2] / 2))  # its top face
    u, v = env.unwrapped.cameras.project(cam, top[None])[0].round().astype(int)
    r, _, b = obs_clean["images"][cam][v, u].astype(int)
    assert r > b + 60  # standard shows the orange workpiece there
    r, _, b = obs["images"][cam][v, u].astype(int)
    assert b > r  # the occluder's slate blue instead
    assert np.abs(obs["images"][cam].astype(int) - obs_clean["images"][cam]).mean() > 5


def test_parked_occluders_are_out_of_every_view(smoke_env):
    env = smoke_env("target_occlusion")
    env.reset()
    base = env.unwrapped
    base.scenario.park(base.platform.bc)
    assert all(v.occluder_centre is None for v in inspect_target(env).values())


def _rollout(env, seed: int, steps: int = 4) -> list[dict]:
    obs, _ = env.reset(seed=seed)
    frames, a = [obs], _hold(env)
    for _ in range(steps):
        a = a + np.float32(0.01)
        frames.append(env.step(a)[0])
    return frames


def _same(a: dict, b: dict) -> bool:
    return all(np.array_equal(a["images"][c], b["images"][c]) for c in a["images"]) and all(
        np.array_equal(a[k], b[k]) for k in ("qpos", "qvel", "effort")
    )


def test_same_seed_same_images_and_pickle(smoke_env):
    e1, e2 = smoke_env("target_occlusion"), smoke_env("target_occlusion")
    r1 = _rollout(e1, 7)
    assert all(_same(a, b) for a, b in zip(r1, _rollout(e2, 7), strict=True))
    assert all(_same(a, b) for a, b in zip(r1, _rollout(e1, 7), strict=True))  # reset repeats
    assert not _same(r1[0], _rollout(e2, 8)[0])
    clone = pickle.loads(pickle.dumps(e1))
    try:
        assert all(_same(a, b) for a, b in zip(r1, _rollout(clone, 7), strict=True))
        ids = e1.unwrapped.scenario.occluder_ids
        assert clone.unwrapped.scenario.occluder_ids == ids
        bc1, bc2 = e1.unwrapped.platform.bc, clone.unwrapped.platform.bc
        assert [bc1.getVisualShapeData(b) for b in ids] == [bc2.getVisualShapeData(b) for b in ids]
    finally:
        clone.close()


def test_occluders_come_back_in_a_rebuilt_world(smoke_env):
    env = smoke_env("target_occlusion")
    first = _rollout(env, 2)
    env.unwrapped.platform.poisoned = True  # reset then builds a new world
    assert all(_same(a, b) for a, b in zip(first, _rollout(env, 2), strict=True))


def test_bad_parameters_are_clear_errors():
    with pytest.raises(ValueError, match="hidden_fraction"):
        TargetOcclusionParams(hidden_fraction=(0.5, 0.3))
    with pytest.raises(ValueError, match="visible_limit"):
        TargetOcclusionParams(visible_limit=0.6)
