"""DETR-style transformer blocks and positional encodings (as ACT uses them).

Positions are added to queries and keys at every layer, not to values (DETR / ACT). Layers are
post-norm by default (ACT's `pre_norm=False`); the decoder returns its LAST layer's output after
a final LayerNorm (ACT's code feeds the head from the first of 7 layers by mistake: not copied).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def sine_1d(length: int, dim: int, device: torch.device | None = None) -> Tensor:
    """Fixed sinusoidal table (Vaswani et al.): (length, dim)."""
    pos = torch.arange(length, dtype=torch.float32, device=device)[:, None]  # (L, 1)
    i = torch.arange(dim // 2, dtype=torch.float32, device=device)[None]  # (1, dim/2)
    angle = pos / (10000.0 ** (2 * i / dim))  # (L, dim/2)
    out = torch.zeros(length, dim, device=device)
    out[:, 0::2] = torch.sin(angle)
    out[:, 1::2] = torch.cos(angle[:, : dim - dim // 2])
    return out


def sine_2d(height: int, width: int, dim: int, device: torch.device | None = None) -> Tensor:
    """DETR's normalised 2D sine embedding: (H*W, dim), first half y, second half x."""
    half = dim // 2
    eps, scale = 1e-6, 2 * math.pi
    y = torch.arange(1, height + 1, dtype=torch.float32, device=device) / (height + eps) * scale
    x = torch.arange(1, width + 1, dtype=torch.float32, device=device) / (width + eps) * scale
    t = torch.arange(half, dtype=torch.float32, device=device)
    t = 10000.0 ** (2 * (t // 2) / half)  # (half,)
    py, px = y[:, None] / t, x[:, None] / t  # (H, half), (W, half)
    py = torch.stack((py[:, 0::2].sin(), py[:, 1::2].cos()), dim=2).flatten(1)  # (H, half)
    px = torch.stack((px[:, 0::2].sin(), px[:, 1::2].cos()), dim=2).flatten(1)  # (W, half)
    pos = torch.cat(
        (py[:, None].expand(height, width, half), px[None].expand(height, width, half)), dim=2
    )  # (H, W, dim)
    return pos.reshape(height * width, dim)  # (HW, dim)


def _with_pos(x: Tensor, pos: Tensor | None) -> Tensor:
    return x if pos is None else x + pos


class Attention(nn.Module):
    """Batch-first multi-head attention on `F.scaled_dot_product_attention`.

    The maths of `nn.MultiheadAttention` (separate q/k/v projections, output projection, key
    padding mask with True = ignore) with far less per-call overhead, which dominates at batch 1
    on the short sequences of the correlation blocks (row/column attention over 3-20 tokens).
    Returns `(output, None)` like `nn.MultiheadAttention(..., need_weights=False)`.
    """

    def __init__(self, d_model: int, n_heads: int, dropout: float = 0.0) -> None:
        super().__init__()
        if d_model % n_heads:
            raise ValueError(f"d_model ({d_model}) must be a multiple of n_heads ({n_heads})")
        self.q_proj, self.k_proj, self.v_proj, self.out_proj = (
            nn.Linear(d_model, d_model) for _ in range(4)
        )
        for lin in (self.q_proj, self.k_proj, self.v_proj):
            nn.init.xavier_uniform_(lin.weight)
            nn.init.zeros_(lin.bias)
        nn.init.zeros_(self.out_proj.bias)
        self.n_heads, self.dropout = n_heads, dropout

    def forward(
        self,
        query: Tensor,
        key: Tensor,
        value: Tensor,
        key_padding_mask: Tensor | None = None,
        need_weights: bool = False,
    ) -> tuple[Tensor, None]:
        b, lq, d = query.shape
        lk, h = key.shape[1], self.n_heads
        q = self.q_proj(query).view(b, lq, h, d // h).transpose(1, 2)  # (B, h, Lq, d/h)
        k = self.k_proj(key).view(b, lk, h, d // h).transpose(1, 2)  # (B, h, Lk, d/h)
        v = self.v_proj(value).view(b, lk, h, d // h).transpose(1, 2)
        mask = None if key_padding_mask is None else ~key_padding_mask[:, None, None, :]
        o = F.scaled_dot_product_attention(
            q, k, v, attn_mask=mask, dropout_p=self.dropout if self.training else 0.0
        )  # (B, h, Lq, d/h)
        return self.out_proj(o.transpose(1, 2).reshape(b, lq, d)), None  # (B, Lq, d)


class FeedForward(nn.Module):
    def __init__(self, d_model: int, dim_ff: int, dropout: float) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(d_model, dim_ff),
            nn.ReLU(inplace=True),
            nn.Dropout(dropout),
            nn.Linear(dim_ff, d_model),
        )

    def forward(self, x: Tensor) -> Tensor:
        return self.net(x)


class EncoderLayer(nn.Module):
    """Self-attention + feed-forward over (B, L, D) tokens."""

    def __init__(
        self, d_model: int, n_heads: int, dim_ff: int, dropout: float, pre_norm: bool = False
    ) -> None:
        super().__init__()
        self.attn = Attention(d_model, n_heads, dropout)
        self.ff = FeedForward(d_model, dim_ff, dropout)
        self.norm1, self.norm2 = nn.LayerNorm(d_model), nn.LayerNorm(d_model)
        self.drop1, self.drop2 = nn.Dropout(dropout), nn.Dropout(dropout)
        self.pre_norm = pre_norm

    def forward(self, x: Tensor, pos: Tensor | None = None, pad: Tensor | None = None) -> Tensor:
        """x, pos: (B, L, D); pad: optional bool (B, L), True = ignore that key."""
        if self.pre_norm:
            h = self.norm1(x)
            q = _with_pos(h, pos)
            a = self.attn(q, q, h, key_padding_mask=pad, need_weights=False)[0]
            x = x + self.drop1(a)
            return x + self.drop2(self.ff(self.norm2(x)))
        q = _with_pos(x, pos)
        a = self.attn(q, q, x, key_padding_mask=pad, need_weights=False)[0]
        x = self.norm1(x + self.drop1(a))
        return self.norm2(x + self.drop2(self.ff(x)))


class DecoderLayer(nn.Module):
    """Self-attention over queries, cross-attention to memory, feed-forward."""

    def __init__(
        self, d_model: int, n_heads: int, dim_ff: int, dropout: float, pre_norm: bool = False
    ) -> None:
        super().__init__()
        self.self_attn = Attention(d_model, n_heads, dropout)
        self.cross_attn = Attention(d_model, n_heads, dropout)
        self.ff = FeedForward(d_model, dim_ff, dropout)
        self.norm1, self.norm2, self.norm3 = (nn.LayerNorm(d_model) for _ in range(3))
        self.drop1, self.drop2, self.drop3 = (nn.Dropout(dropout) for _ in range(3))
        self.pre_norm = pre_norm

    def forward(
        self, x: Tensor, memory: Tensor, pos: Tensor | None, query_pos: Tensor | None
    ) -> Tensor:
        if self.pre_norm:
            h = self.norm1(x)
            q = _with_pos(h, query_pos)
            x = x + self.drop1(self.self_attn(q, q, h, need_weights=False)[0])
            h = self.norm2(x)
            a = self.cross_attn(
                _with_pos(h, query_pos), _with_pos(memory, pos), memory, need_weights=False
            )[0]
            x = x + self.drop2(a)
            return x + self.drop3(self.ff(self.norm3(x)))
        q = _with_pos(x, query_pos)
        x = self.norm1(x + self.drop1(self.self_attn(q, q, x, need_weights=False)[0]))
        a = self.cross_attn(
            _with_pos(x, query_pos), _with_pos(memory, pos), memory, need_weights=False
        )[0]
        x = self.norm2(x + self.drop2(a))
        return self.norm3(x + self.drop3(self.ff(x)))


class Encoder(nn.Module):
    def __init__(
        self, n_layers: int, d_model: int, n_heads: int, dim_ff: int, dropout: float, pre_norm: bool
    ) -> None:
        super().__init__()
        self.layers = nn.ModuleList(
            EncoderLayer(d_model, n_heads, dim_ff, dropout, pre_norm) for _ in range(n_layers)
        )
        # DETR: a final norm only in the pre-norm variant (post-norm layers end normalised)
        self.norm = nn.LayerNorm(d_model) if pre_norm else nn.Identity()

    def forward(self, x: Tensor, pos: Tensor | None = None, pad: Tensor | None = None) -> Tensor:
        for layer in self.layers:
            x = layer(x, pos, pad)
        return self.norm(x)


class Decoder(nn.Module):
    def __init__(
        self, n_layers: int, d_model: int, n_heads: int, dim_ff: int, dropout: float, pre_norm: bool
    ) -> None:
        super().__init__()
        self.layers = nn.ModuleList(
            DecoderLayer(d_model, n_heads, dim_ff, dropout, pre_norm) for _ in range(n_layers)
        )
        self.norm = nn.LayerNorm(d_model)

    def forward(self, x: Tensor, memory: Tensor, pos: Tensor | None, query_pos: Tensor) -> Tensor:
        for layer in self.layers:
            x = layer(x, memory, pos, query_pos)
        return self.norm(x)  # the LAST layer's output feeds the head
