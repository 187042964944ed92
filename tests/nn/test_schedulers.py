"""DDPM / DDIM scheduler against closed forms."""

from __future__ import annotations

import math

import pytest
import torch

from corract.nn.schedulers import NoiseScheduler, make_betas


def test_squaredcos_cap_v2_alphas_cumprod_closed_form() -> None:
    T = 100
    s = NoiseScheduler(T, "squaredcos_cap_v2")
    f = lambda t: math.cos((t / T + 0.008) / 1.008 * math.pi / 2) ** 2
    closed = torch.tensor([f(i + 1) / f(0) for i in range(T)], dtype=torch.float64)
    # the product telescopes to abar(t+1)/abar(0) except where beta is capped at 0.999 (the last)
    capped = make_betas(T) >= 0.999
    assert capped.sum() == 1 and bool(capped[-1])
    torch.testing.assert_close(s.alphas_cumprod[:-1], closed[:-1], rtol=1e-10, atol=1e-12)
    torch.testing.assert_close(s.alphas_cumprod[-1], s.alphas_cumprod[-2] * 0.001)


def test_timesteps_leading_spacing() -> None:
    s = NoiseScheduler(100, kind="ddim")
    s.set_timesteps(10)
    assert s.timesteps.tolist() == [90, 80, 70, 60, 50, 40, 30, 20, 10, 0]
    with pytest.raises(ValueError, match="inference steps"):
        s.set_timesteps(101)


@pytest.mark.parametrize(("kind", "steps"), [("ddim", 100), ("ddim", 10), ("ddpm", 1)])
def test_denoising_with_the_true_noise_gives_x0_back(kind: str, steps: int) -> None:
    g = torch.Generator().manual_seed(0)
    # float64: at t = 99 abar is ~1e-5 and x0 = (x - sqrt(1 - abar) eps) / sqrt(abar) amplifies
    # float32 rounding 300x
    x0 = torch.rand(4, 16, 7, generator=g, dtype=torch.float64) * 2 - 1
    eps = torch.randn(4, 16, 7, generator=g, dtype=torch.float64)
    s = NoiseScheduler(100, kind=kind)
    s.set_timesteps(steps)
    t0 = int(s.timesteps[0])
    x = s.add_noise(x0, eps, torch.full((4,), t0))
    torch.testing.assert_close(
        x, math.sqrt(s.alphas_cumprod[t0]) * x0 + math.sqrt(1 - s.alphas_cumprod[t0]) * eps
    )
    for t in s.timesteps.tolist():
        x = s.step(eps, t, x, generator=g)
    torch.testing.assert_close(x, x0, rtol=1e-9, atol=1e-9)


def test_ddpm_step_samples_the_marginal_of_x_prev() -> None:
    # With the true noise, x_{t-1} from q(x_{t-1} | x_t, x0) is marginally
    # N(sqrt(abar_{t-1}) x0, 1 - abar_{t-1}) over eps.
    g = torch.Generator().manual_seed(1)
    s = NoiseScheduler(100, kind="ddpm", clip_sample=False)
    t, n = 40, 200_000
    x0 = torch.full((n, 1), 0.3, dtype=torch.float64)
    eps = torch.randn(n, 1, generator=g, dtype=torch.float64)
    x_t = s.add_noise(x0, eps, torch.full((n,), t))
    x_prev = s.step(eps, t, x_t, generator=g)
    ab = float(s.alphas_cumprod[t - 1])
    assert abs(float(x_prev.mean()) - math.sqrt(ab) * 0.3) < 5e-3
    assert abs(float(x_prev.var()) - (1 - ab)) < 5e-3
