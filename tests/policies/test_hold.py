"""The learned hold (`hold_dims`, ACT and corract): a head that predicts where the demonstration
is at rest for good, trained on labels from the pair cache, and a latch that keeps the arm's
targets still from the first query it predicts at rest until the next episode."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from corract.compose import compose_params
from corract.data.grip import at_rest
from corract.policies import load_policy, make_policy, save_policy

ARM = (0, 1, 2, 3, 4, 5)


def _policy(name: str, features, dims=ARM, **kw):
    p = compose_params("smoke")
    cfg = dataclasses.replace(p.policy_config(name), hold_dims=dims, **kw)
    return make_policy(name, cfg, features, None, p.inference).eval()


def test_the_label_is_rest_until_each_episodes_end() -> None:
    # two episodes back to back, dims 0 and 1: the first stops moving dim 0 at frame 2 and dim 1
    # at frame 3 (within 0.01); the second moves back to where it was at frame 1 (not at rest
    # until its last frame, as a wide suffix range counts, not the last step)
    a = np.array(
        [[0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [1.0, 0.3], [1.005, 0.3],  # episode 0
         [0.0, 0.0], [0.2, 0.0], [0.0, 0.0], [0.2, 0.0]],  # episode 1
        np.float32,
    )  # fmt: skip
    ends = np.array([5, 9])
    got = at_rest(a, ends, (0, 1), tol=0.01)
    np.testing.assert_array_equal(got, [0, 0, 0, 1, 1, 0, 0, 0, 1])
    np.testing.assert_array_equal(at_rest(a, ends, (0,), tol=0.01), [0, 0, 1, 1, 1, 0, 0, 0, 1])
    np.testing.assert_array_equal(at_rest(a, ends, (0,), tol=0.0), [0, 0, 0, 0, 1, 0, 0, 0, 1])
    with pytest.raises(ValueError, match="tol must be >= 0"):
        at_rest(a, ends, (0,), tol=-1.0)


def test_settings_are_checked(smoke_features) -> None:
    cfg = compose_params("smoke").policy_config("act")
    with pytest.raises(ValueError, match="hold_dims must be distinct"):
        dataclasses.replace(cfg, hold_dims=(1, 1))
    with pytest.raises(ValueError, match="hold_threshold"):
        dataclasses.replace(cfg, hold_threshold=1.0)
    with pytest.raises(ValueError, match=r"hold_dims: expected action dims in \[0, 7\)"):
        _policy("act", smoke_features, dims=(7,))


@pytest.mark.parametrize("name", ("act", "corract"))
def test_the_hold_loss_trains_the_head(name, smoke_features, make_batch) -> None:
    f = smoke_features
    torch.manual_seed(0)
    policy = _policy(name, f, hold_weight=2.0)
    batch = {k: v for k, v in make_batch(f, 2, 3, policy.prev_cameras).items() if k != "hold"}
    with pytest.raises(KeyError, match="hold: a policy with hold_dims needs"):
        policy.compute_loss(batch)
    labels = torch.zeros(2, f.chunk_size)
    labels[:, f.chunk_size // 2 :] = 1.0
    losses = []
    for bias in (-20.0, 20.0):  # the head says "moving" everywhere, then "at rest" everywhere
        with torch.no_grad():
            policy.hold_head.weight.zero_()
            policy.hold_head.bias.fill_(bias)
        torch.manual_seed(1)
        losses.append(policy.compute_loss(dict(batch, hold=labels)))
    # wrong on the valid half at rest (the last two steps are padding), then on the moving half:
    # about 20 nats per wrong step, over the k - 2 valid steps
    k = f.chunk_size
    n_rest = k - 2 - k // 2
    assert float(losses[0]["hold"]) == pytest.approx(20.0 * n_rest / (k - 2), rel=1e-3)
    assert float(losses[1]["hold"]) == pytest.approx(20.0 * (k // 2) / (k - 2), rel=1e-3)
    assert float(losses[1]["hold_acc"]) == pytest.approx(n_rest / (k - 2))
    for out in losses:
        rest = out["loss"] - 2.0 * out["hold"]
        torch.testing.assert_close(rest, losses[0]["loss"] - 2.0 * losses[0]["hold"])
    # the head's gradient comes from that loss
    policy.train()
    policy.compute_loss(dict(batch, hold=labels))["loss"].backward()
    assert policy.hold_head.bias.grad is not None and float(policy.hold_head.bias.grad.abs()) > 0


@pytest.mark.parametrize("name", ("act", "corract"))
def test_the_latch_keeps_the_arm_from_the_first_step_at_rest(name, smoke_features, make_batch):
    f = smoke_features
    torch.manual_seed(0)
    policy = _policy(name, f)
    plain = _policy(name, f, dims=())
    plain.load_state_dict({k: v for k, v in policy.state_dict().items() if "hold_head" not in k})
    obs = [
        {k: v for k, v in make_batch(f, 1, s, policy.prev_cameras).items() if "action" not in k}
        for s in range(3)
    ]
    with torch.no_grad():
        policy.hold_head.weight.zero_()
        policy.hold_head.bias.fill_(-5.0)  # "still moving": the network's chunk, unchanged
    policy.reset()
    unchanged = plain.predict_action_chunk(obs[0])
    torch.testing.assert_close(policy.predict_action_chunk(obs[0]), unchanged)
    with torch.no_grad():
        policy.hold_head.bias.fill_(5.0)  # "at rest" from now on
    first = policy.predict_action_chunk(obs[1])  # (1, k, D)
    want = plain.predict_action_chunk(obs[1])
    arm = list(ARM)
    torch.testing.assert_close(first[0, :, arm], want[0, :1, arm].expand(f.chunk_size, -1))
    with torch.no_grad():
        policy.hold_head.bias.fill_(-5.0)  # latched: a later "moving" does not release it
    later = policy.predict_action_chunk(obs[2])
    other = plain.predict_action_chunk(obs[2])
    assert not torch.allclose(other[0, :, arm], want[0, :1, arm].expand(f.chunk_size, -1))
    torch.testing.assert_close(later[0, :, arm], want[0, :1, arm].expand(f.chunk_size, -1))
    torch.testing.assert_close(later[0, :, 6], other[0, :, 6])  # the gripper stays the network's
    with pytest.raises(RuntimeError, match="call reset"):
        policy.predict_action_chunk({k: torch.cat([v, v]) if torch.is_tensor(v) else
                                     {c: torch.cat([x, x]) for c, x in v.items()}
                                     for k, v in obs[2].items()})  # fmt: skip
    policy.reset()  # a new episode: nothing latched
    torch.testing.assert_close(policy.predict_action_chunk(obs[2]), other)


def test_the_policy_file_keeps_the_hold(tmp_path, smoke_features) -> None:
    policy = _policy("act", smoke_features, hold_rest_rad=0.002, hold_threshold=0.7)
    save_policy(policy, tmp_path / "p.ckpt")
    loaded = load_policy(tmp_path / "p.ckpt")
    assert loaded.hold_label == (ARM, 0.002) and loaded.config.hold_threshold == 0.7
    for a, b in zip(policy.hold_head.parameters(), loaded.hold_head.parameters(), strict=True):
        torch.testing.assert_close(a, b)
    assert _policy("act", smoke_features, dims=()).hold_label is None


def test_each_closed_loop_episode_starts_unlatched(smoke_features) -> None:
    """The closed loop's `PolicySource.reset` (every episode) releases a latched hold."""
    from corract.rollout import PolicySource

    f = smoke_features
    torch.manual_seed(0)
    policy = _policy("act", f)
    black = np.zeros((f.image_height, f.image_width, 3), np.uint8)
    obs = {
        "qpos": np.linspace(-0.5, 0.5, f.state_dim).astype(np.float32),
        "effort": np.zeros(f.state_dim, np.float32),
        "images": dict.fromkeys(f.cameras, black),
    }
    src = PolicySource(policy, gap=1)
    with torch.no_grad():
        policy.hold_head.weight.zero_()
        policy.hold_head.bias.fill_(5.0)
    src.reset(obs, 0)
    src.observe(obs)
    held = src.predict(obs)  # (k, D): latched at once
    assert np.ptp(held[:, :6], axis=0).max() == 0.0
    with torch.no_grad():
        policy.hold_head.bias.fill_(-5.0)
    src.reset(obs, 1)  # the next episode
    src.observe(obs)
    free = src.predict(obs)
    assert np.ptp(free[:, :6], axis=0).max() > 0.0  # the network's own, moving chunk
