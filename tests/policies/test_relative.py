"""Relative actions (`relative_dims`): targets are offsets from the sample's qpos, normalised by
the pair cache's delta statistics, and every policy still returns absolute actions."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from corract.compose import compose_params
from corract.data.pairs import compute_delta_stats, compute_stats, pair_indices
from corract.policies import load_policy, make_policy, save_policy
from corract.policies.registry import registered_policies

REL = (0, 1, 2, 3, 4, 5)  # the arm's joints; the gripper (dim 6) stays absolute


def _stats(k: int) -> dict[str, list[float]]:
    """Statistics of a slow random walk: offsets spread far less than the absolute targets."""
    rng = np.random.default_rng(0)
    q = np.cumsum(0.01 * rng.standard_normal((400, 7)), axis=0).astype(np.float32) + 1.0
    a = np.roll(q, -1, axis=0)
    idx = pair_indices(np.array([200, 400]), 1, k)
    st = compute_stats(q, a, 0.01)
    st |= compute_delta_stats(q, a, idx["chunk_index"], idx["chunk_is_pad"], 0.01, st)
    return {key: v.tolist() for key, v in st.items()}


def _policy(name: str, features, stats, dims=REL):
    p = compose_params("smoke")
    cfg = dataclasses.replace(p.policy_config(name), relative_dims=dims)
    if name == "dp":
        cfg = dataclasses.replace(cfg, scheduler="ddim", num_inference_steps=2)
    return make_policy(name, cfg, features, stats, p.inference).eval()


@pytest.mark.parametrize("name", registered_policies())
def test_targets_are_offsets_from_qpos(name: str, smoke_features) -> None:
    f = smoke_features
    stats = _stats(f.chunk_size)
    policy = _policy(name, f, stats)
    g = torch.Generator().manual_seed(0)
    qpos = torch.randn(3, 7, generator=g)
    offset = 0.05 * torch.randn(3, f.chunk_size, 7, generator=g)
    a = qpos[:, None] + offset  # (B, k, D)
    z = policy.norm_action(a, qpos)
    # the relative dims' targets depend on the offset only, not on where the arm is
    z_moved = policy.norm_action(a + 0.7, qpos + 0.7)
    torch.testing.assert_close(z[..., list(REL)], z_moved[..., list(REL)], atol=1e-5, rtol=0)
    assert not torch.allclose(z[..., 6], z_moved[..., 6])  # the gripper stays absolute
    torch.testing.assert_close(policy.unnorm_action(z, qpos), a, atol=1e-5, rtol=0)
    with pytest.raises(ValueError, match="relative_dims need the qpos"):
        policy.norm_action(a)


def test_act_chunk_follows_qpos(smoke_features, make_batch) -> None:
    """A zeroed head predicts the mean offset: the returned chunk is qpos plus it."""
    f = smoke_features
    stats = _stats(f.chunk_size)
    policy = _policy("act", f, stats)
    torch.nn.init.zeros_(policy.head.weight)
    torch.nn.init.zeros_(policy.head.bias)
    obs = {k: v for k, v in make_batch(f, 2).items() if not k.startswith("action")}
    chunk = policy.predict_action_chunk(obs)  # (2, k, D)
    want = torch.tensor(stats["delta_mean"])[:6] + obs["qpos"][:, None, :6]
    torch.testing.assert_close(chunk[..., :6], want.expand_as(chunk[..., :6]))
    torch.testing.assert_close(
        chunk[..., 6], torch.full_like(chunk[..., 6], stats["action_mean"][6])
    )


@pytest.mark.parametrize("name", registered_policies())
def test_policy_file_keeps_the_delta_stats(name: str, smoke_features, make_batch, tmp_path) -> None:
    f = smoke_features
    policy = _policy(name, f, _stats(f.chunk_size))
    path = save_policy(policy, tmp_path / f"{name}.ckpt")
    loaded = load_policy(path)
    assert loaded.relative_dims == REL
    assert loaded.stats() == policy.stats() and "delta_mean" in loaded.stats()
    obs = {
        k: v
        for k, v in make_batch(f, 1, 1, policy.prev_cameras).items()
        if not k.startswith("action")
    }
    torch.manual_seed(0)
    a = policy.predict_action_chunk(obs)
    torch.manual_seed(0)
    torch.testing.assert_close(loaded.predict_action_chunk(obs), a)


def test_old_stats_and_bad_dims_are_refused(smoke_features) -> None:
    f = smoke_features
    stats = _stats(f.chunk_size)
    old = {k: v for k, v in stats.items() if not k.startswith("delta")}
    with pytest.raises(ValueError, match=r"delta_mean.*corract data pairs"):
        _policy("act", f, old)
    with pytest.raises(ValueError, match=r"delta_min.*corract data pairs"):
        _policy("dp", f, {k: v for k, v in stats.items() if k not in ("delta_min", "delta_max")})
    for dims in ((0, 0), (7,), (-1,)):
        with pytest.raises(ValueError, match="relative_dims: expected distinct dims in"):
            _policy("corract", f, stats, dims)
