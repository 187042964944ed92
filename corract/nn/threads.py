"""Run a block of small-tensor inference work on one intra-op thread.

At batch 1 the correlation network (and ACT's transformer) are hundreds of tiny matmuls, norms and
attention calls on a few dozen tokens. With more than one torch thread each of them is a parallel
region whose threads must meet at a barrier; on a 2-core machine that the simulator or another
process shares, a thread that is not scheduled stalls every region (measured: the correlation
net at 2 threads on a loaded machine, 780 ms; on one thread, 11 ms). One thread computes exactly
the same values; only the work split changes.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch


@contextmanager
def intra_op_threads(n: int) -> Iterator[None]:
    """Set torch's intra-op thread count to `n` for the block, then restore it."""
    if n < 1:
        raise ValueError(f"intra_op_threads: n must be >= 1, got {n}")
    before = torch.get_num_threads()
    if before == n:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)
