"""State velocity (`state_velocity`, ACT and corract): the proprio token also reads the step
qpos_t - qpos_{t-gap}, normalised by the pair cache's qstep statistics."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from corract.compose import compose_params
from corract.data.pairs import compute_stats, compute_step_stats, pair_indices
from corract.policies import load_policy, make_policy, save_policy

ACTS = ("act", "corract")


def _stats() -> dict[str, list[float]]:
    rng = np.random.default_rng(1)
    q = np.cumsum(0.01 * rng.standard_normal((300, 7)), axis=0).astype(np.float32)
    st = compute_stats(q, np.roll(q, -1, axis=0), 0.01)
    st |= compute_step_stats(q, pair_indices(np.array([100, 300]), 1, 4)["prev_index"])
    return {k: v.tolist() for k, v in st.items()}


def _policy(name: str, features, stats, velocity: bool = True):
    p = compose_params("smoke")
    cfg = dataclasses.replace(p.policy_config(name), state_velocity=velocity)
    return make_policy(name, cfg, features, stats, p.inference).eval()


def _obs(make_batch, f, policy, b: int = 2) -> dict:
    batch = make_batch(f, b, 3, policy.prev_cameras)
    return {k: v for k, v in batch.items() if not k.startswith("action")}


def test_step_stats_are_those_of_qpos_minus_its_previous_frame() -> None:
    rng = np.random.default_rng(0)
    q = rng.standard_normal((12, 3)).astype(np.float32)
    q[:, 2] = 5.0  # a constant dim: its std is floored, not zero
    prev = pair_indices(np.array([5, 12]), 2, 3)["prev_index"]
    st = compute_step_stats(q, prev)
    brute = []
    for start, end in ((0, 5), (5, 12)):
        for t in range(start, end):
            brute.append(q[t] - q[max(t - 2, start)])  # edge padding: zero at the first 2 frames
    brute = np.array(brute, np.float64)
    np.testing.assert_allclose(st["qstep_mean"], brute.mean(0), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(st["qstep_std"][:2], brute.std(0)[:2], rtol=1e-5)
    assert 0 < st["qstep_std"][2] < 1e-3  # floored far below ACT's 0.01: steps are small


@pytest.mark.parametrize("name", ACTS)
def test_chunk_reads_the_step_only_with_state_velocity(name, smoke_features, make_batch) -> None:
    f, stats = smoke_features, _stats()
    torch.manual_seed(0)
    with_v = _policy(name, f, stats)
    obs = _obs(make_batch, f, with_v)
    moved = dict(obs, prev_qpos=obs["prev_qpos"] + 0.05)
    assert not torch.allclose(with_v.predict_action_chunk(obs), with_v.predict_action_chunk(moved))
    # it reads the step: moving both frames alike leaves the step part of the state unchanged
    both = dict(obs, qpos=obs["qpos"] + 0.05, prev_qpos=obs["prev_qpos"] + 0.05)
    torch.testing.assert_close(
        with_v.state_input(both)[:, 7:], with_v.state_input(obs)[:, 7:], atol=1e-4, rtol=0
    )
    assert with_v.state_input(obs).shape == (2, 14)
    without = _policy(name, f, stats, velocity=False)
    torch.testing.assert_close(
        without.predict_action_chunk(obs), without.predict_action_chunk(moved)
    )
    with pytest.raises(KeyError, match=r"prev_qpos: policy .* with state_velocity needs it"):
        with_v.predict_action_chunk({k: v for k, v in obs.items() if k != "prev_qpos"})


def test_old_stats_are_refused_and_files_keep_the_step_stats(
    smoke_features, make_batch, tmp_path
) -> None:
    f, stats = smoke_features, _stats()
    old = {k: v for k, v in stats.items() if not k.startswith("qstep")}
    with pytest.raises(ValueError, match=r"qstep_mean.*state_velocity.*corract data pairs"):
        _policy("corract", f, old)
    _policy("corract", f, old, velocity=False)  # absolute ACT-style state: nothing else needed
    policy = _policy("corract", f, stats)
    loaded = load_policy(save_policy(policy, tmp_path / "corract.ckpt"))
    assert loaded.state_velocity and loaded.stats() == policy.stats()
    obs = _obs(make_batch, f, policy, 1)
    torch.testing.assert_close(loaded.predict_action_chunk(obs), policy.predict_action_chunk(obs))


def test_closed_loop_hands_act_the_qpos_gap_steps_earlier(
    smoke_features, closed_loop_batches
) -> None:
    """ACT has no previous camera, but with state_velocity it needs prev_qpos from the loop."""
    f = smoke_features
    frames = [{"qpos": np.full(7, 0.1 * t, np.float32)} for t in range(4)]
    seen = closed_loop_batches(_policy("act", f, _stats()), 2, frames)
    for t, batch in enumerate(seen):
        want = frames[max(t - 2, 0)]["qpos"]  # edge-padded, as the pair cache pads
        np.testing.assert_array_equal(batch["prev_qpos"][0].numpy(), want)
