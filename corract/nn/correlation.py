"""The paper's inter-frame correlation network (Sec. III-A): cost volume -> motion tokens.

F_t, F_{t-1} (B, C, H, W) -> all-pairs cost volume C(i,j,k,l) = F_t(i,j) . F_{t-1}(k,l) / sqrt(C)
(the 1/sqrt(C) scale is RAFT's, corr.py; the paper writes the plain dot product: `scale=False`)
-> each of the H*W cost maps (H x W) through a strided CNN to a small grid of h' x w' tokens
-> cross-attention of those tokens with n_latents learned queries -> (B, H, W, n_latents, d)
-> n_blocks spatial self-attention blocks (within each location's latents; along rows; along
columns) -> flattened to H * W * n_latents cost tokens of d.

Cost CNN rule (`cost_cnn_plan`): kernel 6, stride 2. Every layer but the last pads by k/2 - 1
(halving: n -> floor(n/2)), the last pads by k/2 (n -> floor(n/2) + 1); widths d / 2^(L-1-i).
The number of layers L is the largest that keeps both output sides >= 2. At the paper's 15x20
this gives L = 3, paddings (2, 2, 3), widths (d/4, d/2, d) and 15x20 -> 7x10 -> 3x5 -> 2x3,
exactly the paper's Table I; at 6x8 (cpu profile) L = 2: 6x8 -> 3x4 -> 2x3; at 3x4 L = 1 -> 2x3.

Positions (the paper leaves them implicit): the h'w' CNN tokens get a learned embedding before
the cross-attention, and the latent grid gets the 2D sine position of its location plus a learned
latent-index embedding before the spatial blocks (attention along an axis needs positions).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from corract.nn.transformer import Attention, EncoderLayer, FeedForward, sine_2d


def cost_volume(f_t: Tensor, f_prev: Tensor, scale: bool = True) -> Tensor:
    """All-pairs correlation: (B, C, H, W) x (B, C, H, W) -> (B, H, W, H, W)."""
    b, c, h, w = f_t.shape
    a = f_t.flatten(2).transpose(1, 2)  # (B, HW, C)
    p = f_prev.flatten(2)  # (B, C, HW)
    corr = torch.bmm(a, p)  # (B, HW, HW): row (i,j) of F_t against every (k,l) of F_{t-1}
    if scale:
        corr = corr / c**0.5
    return corr.view(b, h, w, h, w)  # (B, H, W, H, W)


def _conv_out(n: int, k: int, p: int) -> int:
    return (n + 2 * p - k) // 2 + 1


@dataclass(frozen=True)
class CostCNNPlan:
    paddings: tuple[int, ...]
    channels: tuple[int, ...]
    shapes: tuple[tuple[int, int], ...]  # input shape, then each layer's output


def cost_cnn_plan(
    height: int, width: int, d: int, kernel: int = 6, n_layers: int | None = None
) -> CostCNNPlan:
    """Derive the strided cost-map CNN for H x W maps (rule in the module docstring)."""

    def shapes_for(n: int) -> list[tuple[int, int]]:
        out = [(height, width)]
        for i in range(n):
            p = kernel // 2 if i == n - 1 else kernel // 2 - 1
            h, w = out[-1]
            out.append((_conv_out(h, kernel, p), _conv_out(w, kernel, p)))
        return out

    if n_layers is None:
        n_layers = 1
        while min(shapes_for(n_layers + 1)[-1]) >= 2:
            n_layers += 1
    shapes = shapes_for(n_layers)
    if min(min(s) for s in shapes) < 1:
        raise ValueError(
            f"cost CNN: {n_layers} layers cannot shrink {height}x{width} maps (shapes {shapes})"
        )
    if d % (2 ** (n_layers - 1)):
        raise ValueError(
            f"cost CNN: d ({d}) must be divisible by 2^(layers-1) = {2 ** (n_layers - 1)}"
        )
    paddings = tuple(kernel // 2 if i == n_layers - 1 else kernel // 2 - 1 for i in range(n_layers))
    channels = tuple(d // 2 ** (n_layers - 1 - i) for i in range(n_layers))
    return CostCNNPlan(paddings, channels, tuple(shapes))


class CostCNN(nn.Module):
    """Per-cost-map CNN: (N, 1, H, W) -> (N, d, h', w'), ReLU after all but the last conv."""

    def __init__(self, plan: CostCNNPlan, kernel: int = 6) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        in_ch = 1
        for i, (p, c) in enumerate(zip(plan.paddings, plan.channels, strict=True)):
            layers.append(nn.Conv2d(in_ch, c, kernel, 2, p))
            if i < len(plan.channels) - 1:
                layers.append(nn.ReLU(inplace=True))
            in_ch = c
        self.net = nn.Sequential(*layers)
        self.plan = plan

    def forward(self, x: Tensor) -> Tensor:
        return self.net(x)


class LatentCrossAttention(nn.Module):
    """n_latents learned queries attend to each location's CNN tokens (Key/Value)."""

    def __init__(
        self, d: int, n_heads: int, dim_ff: int, n_latents: int, n_tokens: int, dropout: float
    ):
        super().__init__()
        self.latents = nn.Parameter(torch.randn(n_latents, d) * 0.02)
        self.token_pos = nn.Parameter(torch.randn(n_tokens, d) * 0.02)
        self.attn = Attention(d, n_heads, dropout)
        self.ff = FeedForward(d, dim_ff, dropout)
        self.norm_kv, self.norm1, self.norm2 = nn.LayerNorm(d), nn.LayerNorm(d), nn.LayerNorm(d)

    def forward(self, tokens: Tensor) -> Tensor:
        n = tokens.shape[0]  # tokens: (N, T, d) with N = B*H*W locations
        kv = self.norm_kv(tokens)
        q = self.latents.unsqueeze(0).expand(n, -1, -1)  # (N, L, d)
        x = self.norm1(q + self.attn(q, kv + self.token_pos, kv, need_weights=False)[0])
        return self.norm2(x + self.ff(x))  # (N, L, d)


class SpatialBlock(nn.Module):
    """Within-location attention over the latents, then per latent along rows, then columns."""

    def __init__(self, d: int, n_heads: int, dim_ff: int, dropout: float) -> None:
        super().__init__()
        self.intra = EncoderLayer(d, n_heads, dim_ff, dropout)
        self.rows = EncoderLayer(d, n_heads, dim_ff, dropout)
        self.cols = EncoderLayer(d, n_heads, dim_ff, dropout)

    def forward(self, x: Tensor, pos: Tensor) -> Tensor:
        b, h, w, n_lat, d = x.shape  # x, pos: (B, H, W, L, d)
        x = self.intra(x.reshape(b * h * w, n_lat, d), pos.reshape(b * h * w, n_lat, d))
        x = x.view(b, h, w, n_lat, d)
        # rows: H sequences of length W for every latent
        xr = x.permute(0, 3, 1, 2, 4).reshape(b * n_lat * h, w, d)  # (B*L*H, W, d)
        pr = pos.permute(0, 3, 1, 2, 4).reshape(b * n_lat * h, w, d)
        xr = self.rows(xr, pr).view(b, n_lat, h, w, d)
        # columns: W sequences of length H
        xc = xr.transpose(2, 3).reshape(b * n_lat * w, h, d)  # (B*L*W, H, d)
        pc = pos.permute(0, 3, 2, 1, 4).reshape(b * n_lat * w, h, d)
        xc = self.cols(xc, pc).view(b, n_lat, w, h, d)
        return xc.permute(0, 3, 2, 1, 4).contiguous()  # (B, H, W, L, d)


class CorrelationNet(nn.Module):
    """F_t, F_{t-1} -> (B, H*W*n_latents, d) cost tokens and their positions.

    `last_shapes` records the measured shapes of the last forward pass (for `model summary`).
    """

    def __init__(
        self,
        feat_hw: tuple[int, int],
        d: int,
        n_heads: int,
        dim_ff: int,
        n_latents: int = 2,
        n_blocks: int = 3,
        scale: bool = True,
        kernel: int = 6,
        n_cnn_layers: int | None = None,
        dropout: float = 0.1,
    ) -> None:
        super().__init__()
        h, w = feat_hw
        self.plan = cost_cnn_plan(h, w, d, kernel, n_cnn_layers)
        self.cnn = CostCNN(self.plan, kernel)
        n_tokens = self.plan.shapes[-1][0] * self.plan.shapes[-1][1]
        self.cross = LatentCrossAttention(d, n_heads, dim_ff, n_latents, n_tokens, dropout)
        self.latent_embed = nn.Parameter(torch.randn(n_latents, d) * 0.02)
        self.blocks = nn.ModuleList(
            SpatialBlock(d, n_heads, dim_ff, dropout) for _ in range(n_blocks)
        )
        self.register_buffer("grid_pos", sine_2d(h, w, d).view(h, w, 1, d), persistent=False)
        self.scale, self.n_latents, self.d = scale, n_latents, d
        self.last_shapes: dict[str, list] = {}

    def forward(self, f_t: Tensor, f_prev: Tensor) -> tuple[Tensor, Tensor]:
        b, _, h, w = f_t.shape
        vol = cost_volume(f_t, f_prev, self.scale)  # (B, H, W, H, W)
        maps = vol.reshape(b * h * w, 1, h, w)  # (B*HW, 1, H, W): one map per F_t location
        chain = [tuple(maps.shape[-2:])]
        x = maps
        for layer in self.cnn.net:
            x = layer(x)
            if isinstance(layer, nn.Conv2d):
                chain.append(tuple(x.shape[-2:]))
        tokens = x.flatten(2).transpose(1, 2)  # (B*HW, h'w', d)
        lat = self.cross(tokens).view(b, h, w, self.n_latents, self.d)  # (B, H, W, L, d)
        pos = (self.grid_pos + self.latent_embed).unsqueeze(0).expand(b, -1, -1, -1, -1)
        for block in self.blocks:
            lat = block(lat, pos)
        # flatten latent-major: L sequences of H*W tokens (the paper's "two 15x20 sequences")
        out = lat.permute(0, 3, 1, 2, 4).reshape(b, self.n_latents * h * w, self.d)
        out_pos = pos.permute(0, 3, 1, 2, 4).reshape(b, self.n_latents * h * w, self.d)
        self.last_shapes = {
            "features": [*f_t.shape[1:]],
            "cost_volume": [*vol.shape[1:]],
            "cnn_chain": [list(s) for s in chain],
            "cnn_tokens": list(tokens.shape[1:]),
            "latents": [*lat.shape[1:]],
            "cost_tokens": list(out.shape[1:]),
        }
        return out, out_pos  # (B, L*H*W, d) each
