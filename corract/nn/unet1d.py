"""diffusion_policy's ConditionalUnet1D: a 1D U-Net over the action horizon with FiLM conditioning.

Layout as real-stanford/diffusion_policy model/diffusion/conditional_unet1d.py (cond_predict_scale
= True, the image-policy setting): sinusoidal diffusion-step embedding -> MLP, concatenated with the
global observation condition; each residual block applies per-channel scale and bias (FiLM).
"""

from __future__ import annotations

import itertools
import math

import torch
from torch import Tensor, nn


class SinusoidalPosEmb(nn.Module):
    def __init__(self, dim: int) -> None:
        super().__init__()
        self.dim = dim

    def forward(self, t: Tensor) -> Tensor:
        half = self.dim // 2
        freq = torch.exp(torch.arange(half, device=t.device) * -(math.log(10000) / (half - 1)))
        arg = t.float()[:, None] * freq[None]  # (B, half)
        return torch.cat((arg.sin(), arg.cos()), dim=-1)  # (B, dim)


class Conv1dBlock(nn.Sequential):
    """Conv1d -> GroupNorm -> Mish."""

    def __init__(self, in_ch: int, out_ch: int, kernel: int, n_groups: int) -> None:
        super().__init__(
            nn.Conv1d(in_ch, out_ch, kernel, padding=kernel // 2),
            nn.GroupNorm(n_groups, out_ch),
            nn.Mish(),
        )


class ConditionalResidualBlock1D(nn.Module):
    def __init__(self, in_ch: int, out_ch: int, cond_dim: int, kernel: int, n_groups: int) -> None:
        super().__init__()
        self.blocks = nn.ModuleList(
            (
                Conv1dBlock(in_ch, out_ch, kernel, n_groups),
                Conv1dBlock(out_ch, out_ch, kernel, n_groups),
            )
        )
        self.out_ch = out_ch
        self.cond_encoder = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * out_ch))
        self.residual = nn.Conv1d(in_ch, out_ch, 1) if in_ch != out_ch else nn.Identity()

    def forward(self, x: Tensor, cond: Tensor) -> Tensor:
        out = self.blocks[0](x)  # (B, C, T)
        scale, bias = self.cond_encoder(cond).view(-1, 2, self.out_ch, 1).unbind(1)  # (B, C, 1)
        out = self.blocks[1](scale * out + bias)
        return out + self.residual(x)


class ConditionalUnet1D(nn.Module):
    """Noisy actions (B, T, A), timesteps (B,), global cond (B, G) -> predicted noise (B, T, A)."""

    def __init__(
        self,
        input_dim: int,
        global_cond_dim: int,
        down_dims: list[int],
        kernel: int = 5,
        n_groups: int = 8,
        step_embed_dim: int = 128,
    ) -> None:
        super().__init__()
        dsed = step_embed_dim
        self.step_encoder = nn.Sequential(
            SinusoidalPosEmb(dsed), nn.Linear(dsed, 4 * dsed), nn.Mish(), nn.Linear(4 * dsed, dsed)
        )
        cond_dim = dsed + global_cond_dim
        dims = [input_dim, *down_dims]
        pairs = list(itertools.pairwise(dims))
        block = lambda i, o: ConditionalResidualBlock1D(i, o, cond_dim, kernel, n_groups)
        self.down = nn.ModuleList()
        for idx, (i, o) in enumerate(pairs):
            last = idx == len(pairs) - 1
            down = nn.Conv1d(o, o, 3, 2, 1) if not last else nn.Identity()
            self.down.append(nn.ModuleList((block(i, o), block(o, o), down)))
        mid = down_dims[-1]
        self.mid = nn.ModuleList((block(mid, mid), block(mid, mid)))
        self.up = nn.ModuleList()
        # as diffusion_policy: every up level upsamples (its is_last test never fires), and the
        # first level's skip is unused
        for i, o in reversed(pairs[1:]):
            up = nn.ConvTranspose1d(i, i, 4, 2, 1)
            self.up.append(nn.ModuleList((block(o * 2, i), block(i, i), up)))
        start = down_dims[0]
        self.final = nn.Sequential(
            Conv1dBlock(start, start, kernel, n_groups), nn.Conv1d(start, input_dim, 1)
        )

    def forward(self, sample: Tensor, timestep: Tensor, global_cond: Tensor) -> Tensor:
        x = sample.transpose(1, 2)  # (B, D, T)
        if timestep.dim() == 0:
            timestep = timestep.expand(x.shape[0])
        cond = torch.cat((self.step_encoder(timestep), global_cond), dim=-1)  # (B, cond_dim)
        skips = []
        for res1, res2, down in self.down:
            x = res2(res1(x, cond), cond)
            skips.append(x)
            x = down(x)
        for m in self.mid:
            x = m(x, cond)
        for res1, res2, up in self.up:
            x = torch.cat((x, skips.pop()), dim=1)  # (B, 2C, T')
            x = res2(res1(x, cond), cond)
            x = up(x)
        return self.final(x).transpose(1, 2)  # (B, T, D)
