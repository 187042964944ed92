"""Evaluation statistics: Wilson intervals and trajectory-cluster divergence.

MASD and RMS jerk are the bench's own (`sim.task`); nothing here recomputes them.

Trajectory clusters (the paper's Fig. on clusters): at every control step a policy predicts a
chunk of future actions; the chunk predicted at step t holds predictions for steps t .. t+k-1.
For a time s, the cluster is every prediction made for s by any chunk. Its divergence is the mean
distance of those points from their mean; the episode's divergence is the mean of that over all
s that at least two chunks predicted (a lone prediction has no spread). Joint space: the
Euclidean distance over the six arm joints (rad). End-effector space: the distance of the tool
points (m) that the predicted joints put the gripper at (the bench's forward kinematics).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95% (by default) Wilson score interval of a binomial proportion; (0, 1) when n = 0."""
    if n <= 0:
        return 0.0, 1.0
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in 0..{n}, got {successes}")
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def cluster_divergence(
    chunks: Sequence[tuple[int, np.ndarray]], horizon: int | None = None
) -> tuple[float, np.ndarray]:
    """Time-averaged divergence of predicted chunks, and the divergence at each step.

    Args:
        chunks: (t, points) pairs: points (k, D) predicted at step t for steps t .. t+k-1.
        horizon: number of steps of the episode (default: the last step any chunk reaches).

    Returns:
        (mean over steps with >= 2 predictions, per-step divergence (horizon,) with NaN where
        fewer than two predictions exist).
    """
    if not chunks:
        return float("nan"), np.zeros(0)
    end = max(t + len(c) for t, c in chunks)
    horizon = end if horizon is None else horizon
    dim = np.asarray(chunks[0][1]).shape[1]
    total = np.zeros((horizon, dim))
    count = np.zeros(horizon)
    for t, c in chunks:  # the mean point of each step, accumulated
        c = np.asarray(c, float)[: max(0, horizon - t)]  # (k', D)
        total[t : t + len(c)] += c
        count[t : t + len(c)] += 1
    mean = total / np.maximum(count, 1)[:, None]  # (horizon, D)
    dist = np.zeros(horizon)
    for t, c in chunks:
        c = np.asarray(c, float)[: max(0, horizon - t)]
        dist[t : t + len(c)] += np.linalg.norm(c - mean[t : t + len(c)], axis=1)
    per_step = np.where(count >= 2, dist / np.maximum(count, 1), np.nan)
    valid = per_step[np.isfinite(per_step)]
    return (float(valid.mean()) if len(valid) else float("nan")), per_step


def tool_points(joints: np.ndarray) -> np.ndarray:
    """(N, 3) world tool points of joint vectors (N, >= 6) (the bench's kinematics)."""
    from sim.geometry import TCP_OFFSET
    from sim.piper import forward_kinematics

    tool = np.array([0.0, 0.0, TCP_OFFSET, 1.0])  # the tool point in the flange frame
    joints = np.asarray(joints, float)
    return np.array([(forward_kinematics(q[:6])[-1] @ tool)[:3] for q in joints])
