"""Synthetic episodes in the real layout, for tests and for the loader benchmark.

Frames are a moving blob on a gradient plus a little noise, so compression and resizing behave
roughly like rendered frames; the joint trajectories are smooth random walks. Nothing here stands
in for recorded demonstrations in the pipeline: only tests and bench/ use it.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from corract.data.episode import episode_name, write_episode
from sim.config import CAMERA_NAMES, JOINT_NAMES


def synthetic_episode(
    rng: np.random.Generator,
    length: int,
    cameras: Sequence[str] = CAMERA_NAMES,
    height: int = 48,
    width: int = 64,
    dim: int = len(JOINT_NAMES),
) -> dict[str, Any]:
    """Keyword arguments for `write_episode` describing one random episode."""
    walk = lambda: np.cumsum(rng.normal(0, 0.01, (length, dim)), axis=0).astype(np.float32)
    qpos = walk()
    yy, xx = np.mgrid[0:height, 0:width]
    images = {}
    for c, cam in enumerate(cameras):
        cy = height / 2 + height / 4 * np.sin(np.linspace(0, 3, length) + c)  # (T,)
        cx = width / 2 + width / 4 * np.cos(np.linspace(0, 2, length) + c)
        d2 = (yy[None] - cy[:, None, None]) ** 2 + (xx[None] - cx[:, None, None]) ** 2  # (T, H, W)
        blob = 200 * np.exp(-d2 / (0.02 * height * width))
        base = (xx * (55 / width))[None] + blob  # (T, H, W)
        frames = np.stack(
            [base, base * 0.8 + 20, np.broadcast_to(yy * (80 / height), base.shape)], -1
        )
        frames = frames + rng.normal(0, 2, frames.shape)  # (T, H, W, 3)
        images[cam] = np.clip(frames, 0, 255).astype(np.uint8)
    return {
        "qpos": qpos,
        "qvel": np.gradient(qpos, axis=0).astype(np.float32),
        "effort": rng.normal(0, 1, (length, dim)).astype(np.float32),
        "action": np.roll(qpos, -1, axis=0),
        "images": images,
        "fps": 10.0,
        "sim": True,
        "scenario": {"name": "synthetic", "target_speed": float(rng.uniform(0.006, 0.012))},
        "success": True,
        "relaxed_success": True,
        "joint_names": JOINT_NAMES[:dim] if dim <= len(JOINT_NAMES) else None,
    }


def write_synthetic_episodes(
    folder: str | os.PathLike,
    lengths: Sequence[int],
    seed: int = 0,
    **kwargs: Any,
) -> list[Path]:
    """Write episodes of the given lengths as `episode_{i:06d}.hdf5` (seeded)."""
    rng = np.random.default_rng(seed)
    paths = []
    for i, length in enumerate(lengths):
        ep = synthetic_episode(rng, length, **kwargs)
        paths.append(write_episode(Path(folder) / episode_name(i), seed=seed + i, **ep))
    return paths
