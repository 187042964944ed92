"""The grip clock (`grip_clock_seconds`, ACT and corract): seconds since the finger force first
reached the onset, counted by one rule for the pair cache and for the closed loop, capped and
scaled into the proprio token."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from corract.compose import compose_params
from corract.data.grip import GripClock, grip_seconds
from corract.policies import load_policy, make_policy, save_policy

FPS, CAP = 10.0, 0.5


def _policy(name: str, features, cap: float = CAP, onset: float = 3.0):
    p = compose_params("smoke")
    cfg = dataclasses.replace(p.policy_config(name), grip_clock_seconds=cap, grip_onset_force=onset)
    return make_policy(name, cfg, features, None, p.inference).eval()


def test_the_clock_starts_at_the_first_onset_of_each_episode() -> None:
    # two episodes back to back: the force reaches 3 N at frame 2 of the first (and drops again
    # at frame 4: the clock runs on), and never in the second
    force = np.array([0, -1, -8, -10.7, 0, -10.7, 0, -2.9, -2.9], np.float32)
    got = grip_seconds(force, np.array([6, 9]), onset=3.0, fps=FPS)
    np.testing.assert_allclose(got, [0, 0, 0, 0.1, 0.2, 0.3, 0, 0, 0], atol=1e-6)
    clock = GripClock(3.0, FPS)
    assert [clock.update(x) for x in force[:6]] == pytest.approx(got[:6].tolist())
    clock.reset()
    assert clock.update(-5.0) == 0.0 and clock.update(0.0) == pytest.approx(0.1)
    with pytest.raises(ValueError, match="onset"):
        GripClock(0.0, FPS)


@pytest.mark.parametrize("name", ("act", "corract"))
def test_the_policy_reads_the_clock_capped_and_scaled(name, smoke_features, make_batch) -> None:
    f = smoke_features
    torch.manual_seed(0)
    policy = _policy(name, f)
    assert policy.grip_onset == 3.0
    batch = make_batch(f, 3, 3, policy.prev_cameras)
    obs = {k: v for k, v in batch.items() if not k.startswith("action")}
    obs["grip_seconds"] = torch.tensor([0.0, 0.2, 7.0])
    state = policy.state_input(obs)
    assert state.shape == (3, f.state_dim + 1)
    torch.testing.assert_close(state[:, -1], torch.tensor([0.0, 0.4, 1.0]))  # /0.5, capped
    late = dict(obs, grip_seconds=torch.full((3,), 0.5))
    assert not torch.allclose(policy.predict_action_chunk(obs), policy.predict_action_chunk(late))
    with pytest.raises(KeyError, match=r"grip_seconds: policy .* with grip_clock_seconds"):
        policy.predict_action_chunk({k: v for k, v in obs.items() if k != "grip_seconds"})

    off = _policy(name, f, cap=0.0)
    assert off.grip_onset is None and off.state_input(obs).shape == (3, f.state_dim)
    torch.testing.assert_close(off.predict_action_chunk(obs), off.predict_action_chunk(late))


def test_bad_clock_settings_are_refused() -> None:
    cfg = compose_params("smoke").policy_config("act")
    with pytest.raises(ValueError, match="grip_clock_seconds must be >= 0"):
        dataclasses.replace(cfg, grip_clock_seconds=-1.0)
    with pytest.raises(ValueError, match="grip_onset_force must be positive"):
        dataclasses.replace(cfg, grip_onset_force=0.0)


def test_a_policy_file_keeps_its_clock(smoke_features, tmp_path) -> None:
    policy = _policy("act", smoke_features, cap=3.5, onset=4.0)
    loaded = load_policy(save_policy(policy, tmp_path / "act.ckpt"))
    assert (loaded.grip_clock, loaded.grip_onset) == (3.5, 4.0)


def test_closed_loop_counts_the_clock_as_the_cache_does(
    smoke_features, closed_loop_batches
) -> None:
    f = smoke_features
    force = [0.0, 0.0, -6.0, -10.7, -10.7, 0.0, -10.7]
    frames = [
        {"qpos": np.zeros(7, np.float32), "effort": np.array([0] * 6 + [x], np.float32)}
        for x in force
    ]
    seen = closed_loop_batches(_policy("act", f), 1, frames)
    got = [float(b["grip_seconds"][0]) for b in seen]
    want = grip_seconds(np.array(force), np.array([len(force)]), 3.0, f.fps)
    np.testing.assert_allclose(got, want, atol=1e-6)
    assert got[2] == 0.0 and got[-1] == pytest.approx(4 / f.fps)


def test_the_latency_benchs_observation_serves_the_clock_and_efforts(smoke_features) -> None:
    from corract.policies.summary import summarize

    p = compose_params("smoke")
    cfg = dataclasses.replace(p.policy_config("act"), grip_clock_seconds=1.0, state_effort=(6,))
    policy = make_policy("act", cfg, smoke_features, None, p.inference).eval()
    assert summarize(policy)["action_chunk"][-1] == smoke_features.action_dim


def test_the_motion_loss_fits_the_chunks_step_differences() -> None:
    """`motion_l1`: zero for a chunk that moves as the demonstration does, wherever it sits; the
    L1 of the difference of steps otherwise, over pairs of valid steps only."""
    from corract.policies.act.model import motion_l1

    target = torch.cumsum(torch.full((1, 4, 2), 0.1), dim=1)  # (B, k, D): moves 0.1 a step
    valid = torch.ones(1, 4, 1)
    assert float(motion_l1(target + 5.0, target, valid)) < 1e-6  # an offset only
    still = torch.zeros(1, 4, 2)
    assert float(motion_l1(still, target, valid)) == pytest.approx(0.1)  # each step 0.1 short
    wild = still.clone()
    wild[0, 3] = 100.0  # the last step is padding: the pair (2, 3) does not count
    valid[0, 3] = 0.0
    assert float(motion_l1(wild, target, valid)) == pytest.approx(0.1)
    with pytest.raises(ValueError, match="motion_weight must be >= 0"):
        dataclasses.replace(compose_params("smoke").policy_config("act"), motion_weight=-1.0)


def test_the_motion_loss_is_part_of_the_training_loss(smoke_features, make_batch) -> None:
    p = compose_params("smoke")
    f = smoke_features
    losses = {}
    for w in (0.0, 2.0):
        cfg = dataclasses.replace(p.policy_config("act"), motion_weight=w)
        torch.manual_seed(0)
        policy = make_policy("act", cfg, f, None, p.inference).eval()
        torch.manual_seed(1)
        losses[w] = policy.compute_loss(make_batch(f, 2, 3, policy.prev_cameras))
    assert "motion" not in losses[0.0]
    torch.testing.assert_close(
        losses[2.0]["loss"], losses[0.0]["loss"] + 2.0 * losses[2.0]["motion"]
    )
