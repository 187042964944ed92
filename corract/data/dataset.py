"""Torch datasets over the frame-pair cache and the LightningDataModule that serves every policy.

A sample (all raw values; the policies normalise with `load_stats` themselves):

```
qpos          float32 (D,)        at t
prev_qpos     float32 (D,)        at t - gap (edge-padded at the episode start)
images        {cam: uint8 (3, H, W)} at t, every camera
prev_images   {cam: uint8 (3, H, W)} at t - gap, cameras in prev_cameras
action        float32 (k, A)      a_t .. a_{t+k-1}; past the episode end the last action repeats
action_is_pad bool (k,)           True past the episode end (all False with end_padding "hold")
effort        float32 (E,)        joint and finger efforts at t (when the cache has them)
grip_seconds  float32 ()          the grip clock at t (`corract.data.grip`), served when a
                                  policy asks for it (`grip_onset`)
hold          float32 (k,)        1 where the chunk's step is at rest for good on the asked dims
                                  (`corract.data.grip.at_rest`), served when a policy asks for it
                                  (`hold_label`: dims, tolerance in rad)
episode_index, frame_index  int64
```

The low-dimensional arrays always live in memory (they are small); frames are read from the Zarr
cache per batch (`__getitems__`), or from RAM in the in-memory mode. DataLoader workers are forked,
so an in-memory cache loaded before they start is shared copy-on-write, not duplicated.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import lightning as L
import numpy as np
import psutil
import torch
from torch.utils.data import DataLoader, Dataset

from corract.data.frames import frame_reader
from corract.data.pairs import load_stats, open_pairs

_LOWDIM = (
    "qpos",
    "action",
    "prev_index",
    "chunk_index",
    "chunk_is_pad",
    "episode_index",
    "frame_index",
)
FEATURE_KEYS = (
    "cameras",
    "image_height",
    "image_width",
    "state_dim",
    "action_dim",
    "chunk_size",
    "correlation_camera",
    "fps",
)


class PairsCache:
    """The arrays of one pair cache: low-dim in memory, frames on disk or in memory."""

    def __init__(self, path: str | os.PathLike, in_memory: bool = False) -> None:
        self.path = Path(path)
        group = open_pairs(self.path)
        self.attrs: dict[str, Any] = dict(group.attrs)
        self.cameras: tuple[str, ...] = tuple(self.attrs["cameras"])
        self.low = {name: group[name][:] for name in _LOWDIM}
        if "effort" in group:  # optional: stores without efforts give caches without them
            self.low["effort"] = group["effort"][:]
        self.episode_ends = group["meta/episode_ends"][:]
        self.in_memory = in_memory
        self._frames: dict[str, Any] = {}
        if in_memory:
            n = self.n_frames  # (N, H, W, 3) per camera, read with the fast shard reader
            self._frames = {
                cam: frame_reader(self.path / "images" / cam).read(np.arange(n))
                for cam in self.cameras
            }

    @property
    def n_frames(self) -> int:
        return int(self.episode_ends[-1])

    @staticmethod
    def frames_nbytes(path: str | os.PathLike) -> int:
        group = open_pairs(path)
        return sum(group[f"images/{c}"].nbytes for c in group.attrs["cameras"])

    def _arrays(self) -> dict[str, Any]:
        if not self._frames:  # opened lazily, per process (readers reopen files after a fork)
            self._frames = {cam: frame_reader(self.path / "images" / cam) for cam in self.cameras}
        return self._frames

    def grip_seconds(self, onset: float) -> np.ndarray:
        """The grip clock of every frame (N,), from the finger force (the last effort dim)."""
        from corract.data.grip import grip_seconds

        if "effort" not in self.low:
            raise KeyError(
                f"{self.path}: the grip clock needs the finger force, and this cache has no "
                "`effort` (its store had none)"
            )
        key = f"grip_seconds@{onset}"
        if key not in self.low:
            fps = float(self.attrs["fps"])
            self.low[key] = grip_seconds(self.low["effort"][:, -1], self.episode_ends, onset, fps)
        return self.low[key]

    def at_rest(self, dims: tuple[int, ...], tol: float) -> np.ndarray:
        """The hold label of every frame (N,) bool (`corract.data.grip.at_rest`)."""
        from corract.data.grip import at_rest

        width = self.low["action"].shape[1]
        if not dims or not all(0 <= d < width for d in dims):
            raise ValueError(
                f"{self.path}: hold dims {list(dims)} must be action dims in [0, {width})"
            )
        key = f"at_rest@{tuple(dims)}@{tol}"
        if key not in self.low:
            self.low[key] = at_rest(self.low["action"], self.episode_ends, tuple(dims), tol)
        return self.low[key]

    def frames(self, cam: str, index: np.ndarray) -> np.ndarray:
        """Frames `index` (B,) of `cam` -> (B, H, W, 3) uint8."""
        arr = self._arrays()[cam]
        if self.in_memory:
            return arr[index]
        # duplicates (edge padding, prev == current frame) are read once
        uniq, inverse = np.unique(index, return_inverse=True)
        return arr.read(uniq)[inverse]

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        if not self.in_memory:
            state["_frames"] = {}
        return state


def _chw(frames: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(frames).permute(0, 3, 1, 2)  # (B, H, W, 3) -> (B, 3, H, W)


class PairsDataset(Dataset):
    """Samples of a pair cache at the frame indices `indices` (default: every frame)."""

    def __init__(
        self,
        pairs_path: str | os.PathLike,
        indices: Sequence[int] | np.ndarray | None = None,
        prev_cameras: Sequence[str] = (),
        in_memory: bool = False,
        *,
        cache: PairsCache | None = None,
        end_padding: Literal["mask", "hold"] = "mask",
        grip_onset: float | None = None,
        hold_label: tuple[tuple[int, ...], float] | None = None,
    ) -> None:
        if end_padding not in ("mask", "hold"):
            raise ValueError(f"end_padding: expected 'mask' or 'hold', got {end_padding!r}")
        self.hold_end = end_padding == "hold"
        self.cache = cache if cache is not None else PairsCache(pairs_path, in_memory=in_memory)
        n = self.cache.n_frames
        self.indices = (
            np.arange(n, dtype=np.int64) if indices is None else np.asarray(indices, np.int64)
        )
        if self.indices.ndim != 1 or (
            len(self.indices) and not 0 <= self.indices.min() <= self.indices.max() < n
        ):
            raise IndexError(f"{pairs_path}: indices must be frame numbers in [0, {n})")
        unknown = sorted(set(prev_cameras) - set(self.cache.cameras))
        if unknown:
            raise ValueError(
                f"prev_cameras {unknown} not in the cache's cameras {list(self.cache.cameras)}"
            )
        self.prev_cameras = tuple(prev_cameras)
        # the grip clock of every frame, when a policy reads it (None: not served)
        self.grip = None if grip_onset is None else self.cache.grip_seconds(grip_onset)
        # the hold label of every frame, when a policy learns one (None: not served)
        self.rest = None if hold_label is None else self.cache.at_rest(*hold_label)

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, i: int) -> dict[str, Any]:
        return self.__getitems__([i])[0]

    def get_batch(self, positions: Sequence[int]) -> dict[str, Any]:
        """A collated batch of the samples at `positions` (B tensors per key)."""
        c, low = self.cache, self.cache.low
        t = self.indices[np.asarray(positions, dtype=np.int64)]  # (B,)
        prev = low["prev_index"][t]
        is_pad = low["chunk_is_pad"][t]  # (B, k)
        if self.hold_end:  # the repeated last action is a target like any other
            is_pad = np.zeros_like(is_pad)
        batch = {
            "qpos": torch.from_numpy(low["qpos"][t]),
            "prev_qpos": torch.from_numpy(low["qpos"][prev]),
            "images": {cam: _chw(c.frames(cam, t)) for cam in c.cameras},
            "prev_images": {cam: _chw(c.frames(cam, prev)) for cam in self.prev_cameras},
            "action": torch.from_numpy(low["action"][low["chunk_index"][t]]),  # (B, k, A)
            "action_is_pad": torch.from_numpy(is_pad),
            "episode_index": torch.from_numpy(low["episode_index"][t]),
            "frame_index": torch.from_numpy(low["frame_index"][t]),
        }
        if "effort" in low:
            batch["effort"] = torch.from_numpy(low["effort"][t])  # (B, E)
        if self.grip is not None:
            batch["grip_seconds"] = torch.from_numpy(self.grip[t])  # (B,)
        if self.rest is not None:  # past the episode end the last frame's label (at rest)
            rest = self.rest[low["chunk_index"][t]]  # (B, k)
            batch["hold"] = torch.from_numpy(rest.astype(np.float32))
        return batch

    def __getitems__(self, positions: Sequence[int]) -> list[dict[str, Any]]:
        """Batched fetch (used by DataLoader): one gather per array, then split per sample."""
        batch = self.get_batch(positions)
        out = []
        for b in range(len(positions)):
            out.append(
                {
                    k: ({c: x[b] for c, x in v.items()} if isinstance(v, dict) else v[b])
                    for k, v in batch.items()
                }
            )
        return out


def split_episodes(
    n_episodes: int, val_fraction: float, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Seeded split of episode numbers: (train, val), sorted; at least one val episode when
    val_fraction > 0 and there are two or more episodes, and always at least one train episode."""
    perm = np.random.default_rng(seed).permutation(n_episodes)
    n_val = 0
    if val_fraction > 0 and n_episodes >= 2:
        n_val = min(n_episodes - 1, max(1, round(n_episodes * val_fraction)))
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])


def frames_of(episodes: np.ndarray, episode_ends: np.ndarray) -> np.ndarray:
    """All frame indices of the given episodes, in order."""
    starts = np.concatenate([[0], episode_ends[:-1]])
    parts = [np.arange(starts[e], episode_ends[e], dtype=np.int64) for e in episodes]
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)


class PairsDataModule(L.LightningDataModule):
    """Train/val loaders over one pair cache, split by episode with a seed."""

    def __init__(
        self,
        pairs_path: str | os.PathLike,
        batch_size: int,
        val_fraction: float,
        seed: int,
        num_workers: int,
        prev_cameras: Sequence[str] = (),
        in_memory: Literal["auto", "always", "never"] = "auto",
        in_memory_max_gb: float = 4.0,
        shuffle_seed: int | None = None,
        end_padding: Literal["mask", "hold"] = "mask",
        grip_onset: float | None = None,
        hold_label: tuple[tuple[int, ...], float] | None = None,
    ) -> None:
        super().__init__()
        self.end_padding, self.grip_onset = end_padding, grip_onset
        self.hold_label = hold_label
        if in_memory not in ("auto", "always", "never"):
            raise ValueError(f"in_memory: expected 'auto', 'always' or 'never', got {in_memory!r}")
        self.pairs_path = Path(pairs_path)
        self.batch_size, self.val_fraction, self.seed = batch_size, val_fraction, seed
        # the split follows `seed` (the data's), the batch order `shuffle_seed` (training's)
        self.shuffle_seed = seed if shuffle_seed is None else shuffle_seed
        self.num_workers, self.prev_cameras = num_workers, tuple(prev_cameras)
        self.in_memory_mode, self.in_memory_max_gb = in_memory, in_memory_max_gb
        attrs = dict(open_pairs(self.pairs_path).attrs)
        self.features: dict[str, Any] = {k: attrs[k] for k in FEATURE_KEYS}
        self.stats: dict[str, np.ndarray] = load_stats(self.pairs_path)
        self.cache: PairsCache | None = None
        self.train_set: PairsDataset | None = None
        self.val_set: PairsDataset | None = None

    def use_memory(self) -> bool:
        """Whether the frames are loaded into RAM: 'auto' does so when they fit the budget and
        half the available memory."""
        if self.in_memory_mode != "auto":
            return self.in_memory_mode == "always"
        need = PairsCache.frames_nbytes(self.pairs_path)
        budget = min(self.in_memory_max_gb * 2**30, 0.5 * psutil.virtual_memory().available)
        return need <= budget

    def setup(self, stage: str | None = None) -> None:
        if self.cache is not None:
            return
        self.cache = PairsCache(self.pairs_path, in_memory=self.use_memory())
        train_eps, val_eps = split_episodes(
            len(self.cache.episode_ends), self.val_fraction, self.seed
        )
        self.train_episodes, self.val_episodes = train_eps, val_eps
        ends = self.cache.episode_ends
        make = lambda eps: PairsDataset(
            self.pairs_path,
            frames_of(eps, ends),
            self.prev_cameras,
            cache=self.cache,
            end_padding=self.end_padding,
            grip_onset=self.grip_onset,
            hold_label=self.hold_label,
        )
        self.train_set, self.val_set = make(train_eps), make(val_eps)

    def _loader(self, ds: PairsDataset, shuffle: bool) -> DataLoader:
        return DataLoader(
            ds,
            batch_size=self.batch_size,
            shuffle=shuffle,
            num_workers=self.num_workers,
            persistent_workers=self.num_workers > 0,
            generator=torch.Generator().manual_seed(self.shuffle_seed) if shuffle else None,
        )

    def train_dataloader(self) -> DataLoader:
        self.setup()
        return self._loader(self.train_set, shuffle=True)

    def val_dataloader(self) -> DataLoader | list:
        self.setup()
        if not len(self.val_set):
            return []  # no validation episodes (val_fraction 0 or a single episode)
        return self._loader(self.val_set, shuffle=False)
