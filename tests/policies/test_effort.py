"""State effort (`state_effort`, ACT and corract): the proprio token also reads chosen dims of the
joint torques and finger force, normalised by the pair cache's effort statistics."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from corract.compose import compose_params
from corract.data.pairs import compute_stats
from corract.policies import load_policy, make_policy, save_policy

FINGER = 6  # the effort dim of the gripper: the finger force


def _stats() -> dict[str, list[float]]:
    rng = np.random.default_rng(1)
    q = np.cumsum(0.01 * rng.standard_normal((300, 7)), axis=0).astype(np.float32)
    st = {k: v.tolist() for k, v in compute_stats(q, np.roll(q, -1, axis=0), 0.01).items()}
    st["effort_mean"] = [0.0, -3.0, -2.0, 0.0, -0.2, 0.0, -5.0]
    st["effort_std"] = [0.1, 2.0, 1.5, 0.05, 0.2, 0.05, 5.0]
    return st


def _policy(name: str, features, stats, dims: tuple[int, ...] = (FINGER,)):
    p = compose_params("smoke")
    cfg = dataclasses.replace(p.policy_config(name), state_effort=dims)
    return make_policy(name, cfg, features, stats, p.inference).eval()


def _obs(make_batch, f, policy, b: int = 2) -> dict:
    batch = make_batch(f, b, 3, policy.prev_cameras)
    obs = {k: v for k, v in batch.items() if not k.startswith("action")}
    obs["effort"] = torch.randn(b, 7, generator=torch.Generator().manual_seed(4))
    return obs


def _with_effort(obs: dict, dim: int, value: float) -> dict:
    e = obs["effort"].clone()
    e[:, dim] = value
    return dict(obs, effort=e)


@pytest.mark.parametrize("name", ("act", "corract"))
def test_chunk_reads_only_the_chosen_efforts(name, smoke_features, make_batch) -> None:
    f, stats = smoke_features, _stats()
    torch.manual_seed(0)
    policy = _policy(name, f, stats)
    obs = _obs(make_batch, f, policy)
    assert policy.state_input(obs).shape == (2, 8)  # qpos (7) and the finger force
    # normalised by the cache's statistics: a grip of -10.7 N is (-10.7 + 5) / 5
    torch.testing.assert_close(
        policy.state_input(_with_effort(obs, FINGER, -10.7))[:, 7], torch.full((2,), -1.14)
    )
    gripped = policy.predict_action_chunk(_with_effort(obs, FINGER, -10.7))
    assert not torch.allclose(policy.predict_action_chunk(obs), gripped)
    torch.testing.assert_close(  # a joint torque it was not told to read changes nothing
        policy.predict_action_chunk(_with_effort(obs, 1, 40.0)), policy.predict_action_chunk(obs)
    )
    without = _policy(name, f, stats, dims=())
    torch.testing.assert_close(
        without.predict_action_chunk(_with_effort(obs, FINGER, -10.7)),
        without.predict_action_chunk(obs),
    )
    with pytest.raises(KeyError, match=r"effort: policy .* with state_effort needs it"):
        policy.predict_action_chunk({k: v for k, v in obs.items() if k != "effort"})


def test_caches_without_efforts_and_bad_dims_are_refused(smoke_features) -> None:
    f, stats = smoke_features, _stats()
    old = {k: v for k, v in stats.items() if not k.startswith("effort")}
    with pytest.raises(ValueError, match=r"effort_mean.*state_effort.*corract data pairs"):
        _policy("act", f, old)
    _policy("act", f, old, dims=())  # ACT's own state needs no efforts
    for bad in ((7,), (6, 6), (-1,)):
        with pytest.raises(ValueError, match=r"state_effort: expected distinct dims in \[0, 7\)"):
            _policy("act", f, stats, dims=bad)
    # random weights without stats (the latency bench): one effort per joint, any dim of them
    bare = _policy("act", f, None, dims=(1,))
    assert bare.state_input({"qpos": torch.zeros(2, 7), "effort": torch.ones(2, 7)}).shape == (2, 8)


def test_a_policy_file_keeps_its_effort_statistics(smoke_features, make_batch, tmp_path) -> None:
    f, stats = smoke_features, _stats()
    policy = _policy("corract", f, stats, dims=(1, FINGER))
    loaded = load_policy(save_policy(policy, tmp_path / "corract.ckpt"))
    assert loaded.state_effort == (1, FINGER) and loaded.stats() == policy.stats()
    obs = _obs(make_batch, f, policy, 1)
    torch.testing.assert_close(loaded.predict_action_chunk(obs), policy.predict_action_chunk(obs))


def test_closed_loop_hands_the_policy_the_current_efforts(
    smoke_features, closed_loop_batches
) -> None:
    f = smoke_features
    frames = [
        {"qpos": np.zeros(7, np.float32), "effort": np.full(7, -t, np.float32)} for t in range(3)
    ]
    seen = closed_loop_batches(_policy("act", f, _stats()), 1, frames)
    for batch, obs in zip(seen, frames, strict=True):
        np.testing.assert_array_equal(batch["effort"][0].numpy(), obs["effort"])
