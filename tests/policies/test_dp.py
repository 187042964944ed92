"""Diffusion Policy specifics: the "limits" normaliser, what the clipped sampler can reach, and the
crop augmentation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from torch import Tensor, nn

from corract.compose import compose_params
from corract.data.pairs import compute_stats
from corract.policies import make_policy
from corract.policies.dp.model import crop_images


def _stats(seed: int = 0) -> tuple[dict, np.ndarray]:
    """Stats of 5000 samples of N(0.3, 0.5^2) per dim: min and max lie beyond +-3 std."""
    x = np.random.default_rng(seed).standard_normal((5000, 7)).astype(np.float32) * 0.5 + 0.3
    return {k: v.tolist() for k, v in compute_stats(x, x, std_min=0.01).items()}, x


def _dp(features, stats, **overrides):
    p = compose_params("smoke")
    cfg = dataclasses.replace(p.policy_config("dp"), **overrides)
    return make_policy("dp", cfg, features, stats, p.inference).eval()


def test_limits_normaliser_round_trip_and_range(smoke_features) -> None:
    stats, x = _stats()
    policy = _dp(smoke_features, stats)
    a = torch.as_tensor(x[:100])
    z = policy.norm_action(a)
    torch.testing.assert_close(policy.unnorm_action(z), a, rtol=0, atol=1e-5)
    lo, hi = torch.tensor(stats["action_min"]), torch.tensor(stats["action_max"])
    torch.testing.assert_close(policy.norm_action(lo), -torch.ones(7), rtol=0, atol=1e-6)
    torch.testing.assert_close(policy.norm_action(hi), torch.ones(7), rtol=0, atol=1e-6)
    assert float(policy.norm_qpos(torch.as_tensor(x)).abs().max()) <= 1 + 1e-6
    assert set(policy.stats()) >= {"qpos_min", "qpos_max", "action_min", "action_max"}


def test_constant_dim_uses_the_range_floor(smoke_features) -> None:
    stats, _ = _stats()
    stats["action_min"][0] = stats["action_max"][0] = 0.5  # a joint that never moved
    policy = _dp(smoke_features, stats, limits_min_range=0.02)
    a = torch.full((1, 7), 0.5)
    assert float(policy.norm_action(a)[0, 0]) == 0.0
    assert float(policy.norm_action(a + 0.01)[0, 0]) == pytest.approx(1.0, rel=1e-4)
    torch.testing.assert_close(policy.unnorm_action(policy.norm_action(a)), a)


class _Oracle(nn.Module):
    """A U-Net that predicts the exact noise of x_t for a known clean sample x0 (normalised)."""

    def __init__(self, x0: Tensor, alphas_cumprod: Tensor) -> None:
        super().__init__()
        self.x0, self.abar = x0, alphas_cumprod

    def forward(self, x: Tensor, t: Tensor, cond: Tensor) -> Tensor:
        a = self.abar[t].to(x.dtype).view(-1, 1, 1)
        return (x - a.sqrt() * self.x0) / (1 - a).sqrt()


@pytest.mark.parametrize("scheduler", ["ddpm", "ddim"])
def test_two_sigma_action_is_reachable_by_the_sampler(
    scheduler: str, smoke_features, make_batch
) -> None:
    """Given the exact noise, the sampler returns mean + 2 std under "limits"; under mean/std
    the same clip_sample clamps it to mean + 1 std (the defect "limits" removes)."""
    stats, _ = _stats()
    mean, std = torch.tensor(stats["action_mean"]), torch.tensor(stats["action_std"])
    assert bool((torch.tensor(stats["action_max"]) > mean + 2 * std).all())
    target = (mean + 2 * std).expand(1, 8, 7)  # (B, horizon, D)
    results = {}
    for mode in ("limits", "mean_std"):
        torch.manual_seed(0)
        policy = _dp(smoke_features, stats, normalization=mode, scheduler=scheduler)
        oracle = _Oracle(policy.norm_action(target), policy.scheduler.alphas_cumprod)
        policy.ema_model.unet = oracle
        obs = make_batch(smoke_features, 1, prev_cameras=policy.prev_cameras)
        results[mode] = policy.predict_action_chunk(obs)
    torch.testing.assert_close(results["limits"], target, rtol=0, atol=1e-4)
    torch.testing.assert_close(results["mean_std"], (mean + std).expand(1, 8, 7), rtol=0, atol=1e-4)


def test_old_cache_stats_are_a_clear_error_for_limits(smoke_features) -> None:
    stats, _ = _stats()
    old = {k: v for k, v in stats.items() if k.endswith(("_mean", "_std"))}
    with pytest.raises(ValueError, match=r"missing 'qpos_min'.*corract data pairs"):
        _dp(smoke_features, old)
    assert _dp(smoke_features, old, normalization="mean_std").stats().keys() == old.keys()


def test_crop_random_at_training_centre_at_inference(smoke_features, make_batch) -> None:
    x = torch.arange(2 * 3 * 10 * 20, dtype=torch.float32).view(2, 3, 10, 20)
    centre = crop_images(x, 8, 18, random=False)
    torch.testing.assert_close(centre, x[:, :, 1:9, 1:19])
    torch.manual_seed(0)
    crops = [crop_images(x, 8, 18, random=True) for _ in range(20)]
    offsets = set()
    for c in crops:
        assert c.shape == (2, 3, 8, 18)
        for b in range(2):  # each crop is a window of its own image
            top, left = divmod(int(c[b, 0, 0, 0] - x[b, 0, 0, 0]), 20)
            torch.testing.assert_close(c[b], x[b, :, top : top + 8, left : left + 18])
            offsets.add((top, left))
    assert len(offsets) > 3
    assert crop_images(x, 10, 20, random=True) is x  # crop_ratio 1: unchanged

    policy = _dp(smoke_features, None)
    assert policy.crop_hw == (round(0.9 * 48), round(0.9 * 64))
    batch = make_batch(smoke_features, 2, prev_cameras=policy.prev_cameras)
    policy.train()
    assert torch.isfinite(policy.compute_loss(batch)["loss"])
    policy.eval()
    obs = {k: v for k, v in batch.items() if not k.startswith("action")}
    c1, c2 = policy._cond(policy.model, obs), policy._cond(policy.model, obs)
    torch.testing.assert_close(c1, c2, rtol=0, atol=0)  # the centre crop: no randomness
