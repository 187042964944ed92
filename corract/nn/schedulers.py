"""DDPM / DDIM noise schedulers (epsilon prediction), written to match diffusers' conventions.

- betas: "squaredcos_cap_v2" (Nichol & Dhariwal): beta_i = min(1 - abar((i+1)/T) / abar(i/T), 0.999)
  with abar(s) = cos((s + 0.008) / 1.008 * pi / 2)^2; or "linear" from beta_start to beta_end.
- timesteps for n inference steps: (arange(n) * (T // n))[::-1] (diffusers' "leading" spacing).
- DDPM step ("fixed_small" variance, the posterior q(x_prev | x_t, x0)); DDIM step with eta = 0
  and alpha_prod of the final step = 1 (set_alpha_to_one). Predicted x0 is clipped to
  [-clip, clip] when clip_sample is on (diffusion_policy's setting).
"""

from __future__ import annotations

import math
from typing import Literal

import torch
from torch import Tensor


def make_betas(
    n: int,
    schedule: Literal["squaredcos_cap_v2", "linear"] = "squaredcos_cap_v2",
    beta_start: float = 1e-4,
    beta_end: float = 0.02,
) -> Tensor:
    if schedule == "linear":
        return torch.linspace(beta_start, beta_end, n, dtype=torch.float64)
    if schedule != "squaredcos_cap_v2":
        raise ValueError(f"unknown beta schedule {schedule!r}")
    abar = lambda s: math.cos((s + 0.008) / 1.008 * math.pi / 2) ** 2
    return torch.tensor(
        [min(1 - abar((i + 1) / n) / abar(i / n), 0.999) for i in range(n)], dtype=torch.float64
    )


class NoiseScheduler:
    """Forward noising for training and the reverse DDPM / DDIM sampler."""

    def __init__(
        self,
        num_train_timesteps: int = 100,
        beta_schedule: Literal["squaredcos_cap_v2", "linear"] = "squaredcos_cap_v2",
        kind: Literal["ddpm", "ddim"] = "ddpm",
        clip_sample: bool = True,
        clip_sample_range: float = 1.0,
        beta_start: float = 1e-4,
        beta_end: float = 0.02,
    ) -> None:
        if kind not in ("ddpm", "ddim"):
            raise ValueError(f"scheduler kind must be 'ddpm' or 'ddim', got {kind!r}")
        self.T = num_train_timesteps
        self.kind = kind
        self.betas = make_betas(num_train_timesteps, beta_schedule, beta_start, beta_end)
        self.alphas_cumprod = torch.cumprod(1.0 - self.betas, dim=0)  # float64 (T,)
        self.clip_sample, self.clip_range = clip_sample, clip_sample_range
        self.timesteps = self.make_timesteps(num_train_timesteps)

    def make_timesteps(self, n: int) -> Tensor:
        if not 1 <= n <= self.T:
            raise ValueError(f"inference steps must be in 1..{self.T}, got {n}")
        step = self.T // n
        return (torch.arange(n) * step).flip(0).long()

    def set_timesteps(self, n: int) -> None:
        self.timesteps = self.make_timesteps(n)

    def _abar(self, t: Tensor, like: Tensor) -> Tensor:
        a = self.alphas_cumprod.to(like.device)[t].to(like.dtype)
        return a.view(-1, *([1] * (like.dim() - 1)))  # broadcast over sample dims

    def add_noise(self, x0: Tensor, noise: Tensor, t: Tensor) -> Tensor:
        """x_t = sqrt(abar_t) x0 + sqrt(1 - abar_t) eps, t: (B,) long."""
        a = self._abar(t, x0)
        return a.sqrt() * x0 + (1 - a).sqrt() * noise

    def step(
        self, eps: Tensor, t: int, x: Tensor, generator: torch.Generator | None = None
    ) -> Tensor:
        """One reverse step from timestep t to the previous timestep of `self.timesteps`."""
        prev_t = t - self.T // len(self.timesteps)
        ab_t = float(self.alphas_cumprod[t])
        ab_prev = float(self.alphas_cumprod[prev_t]) if prev_t >= 0 else 1.0
        x0 = (x - math.sqrt(1 - ab_t) * eps) / math.sqrt(ab_t)
        if self.clip_sample:
            x0 = x0.clamp(-self.clip_range, self.clip_range)
        if self.kind == "ddim":  # eta = 0: deterministic
            return math.sqrt(ab_prev) * x0 + math.sqrt(1 - ab_prev) * eps
        alpha_t = ab_t / ab_prev  # the "current" alpha across the (possibly strided) step
        beta_t = 1 - alpha_t
        c0 = math.sqrt(ab_prev) * beta_t / (1 - ab_t)
        ct = math.sqrt(alpha_t) * (1 - ab_prev) / (1 - ab_t)
        mean = c0 * x0 + ct * x
        if t == 0:
            return mean
        var = max((1 - ab_prev) / (1 - ab_t) * beta_t, 1e-20)
        noise = torch.randn(x.shape, generator=generator, device=x.device, dtype=x.dtype)
        return mean + math.sqrt(var) * noise
