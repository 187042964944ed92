"""Temporal aggregation of overlapping action chunks (ACT's temporal ensembling).

At step t the chunks predicted at steps t - j (j = 0 .. k-1) each hold a prediction for t (entry j
of the chunk made at t - j). They are averaged with weights w_i = exp(-k_agg * i), normalised:
- "paper": i = 0 is the MOST RECENT prediction (j = 0), so the newest chunk weighs most;
- "act": i = 0 is the OLDEST prediction still covering t (ACT's imitate_episodes.py).
"""

from __future__ import annotations

from collections import deque
from typing import Literal

import torch
from torch import Tensor


def aggregation_weights(n: int, k: float, convention: Literal["paper", "act"]) -> Tensor:
    """Normalised weights for n predictions ordered NEWEST first: (n,)."""
    i = torch.arange(n, dtype=torch.float64)
    w = torch.exp(-k * i)  # w[i] for i = 0 .. n-1
    if convention == "act":
        w = w.flip(0)  # newest-first order: the oldest (last) gets i = 0
    elif convention != "paper":
        raise ValueError(f"agg_convention must be 'paper' or 'act', got {convention!r}")
    return (w / w.sum()).float()


class TemporalAggregator:
    """Keeps the last chunk_size chunks and returns the aggregated action for the current step."""

    def __init__(self, chunk_size: int, k: float, convention: Literal["paper", "act"]) -> None:
        self.chunk_size, self.k, self.convention = chunk_size, k, convention
        self.chunks: deque[Tensor] = deque(maxlen=chunk_size)  # newest first

    def reset(self) -> None:
        self.chunks.clear()

    def __call__(self, chunk: Tensor) -> Tensor:
        """Push the chunk predicted now, (B, k, D); return the action for now, (B, D)."""
        if chunk.shape[1] != self.chunk_size:
            raise ValueError(f"expected chunks of {self.chunk_size} actions, got {chunk.shape[1]}")
        self.chunks.appendleft(chunk)
        # entry j of the chunk made j steps ago predicts the current step
        preds = torch.stack([c[:, j] for j, c in enumerate(self.chunks)], dim=0)  # (n, B, D)
        w = aggregation_weights(len(self.chunks), self.k, self.convention).to(preds)
        return (w[:, None, None] * preds).sum(0)  # (B, D)
