"""The frame-pair cache: the episode store resized to the training resolution, with the indices a
training sample needs precomputed.

```
PAIRS.zarr/
  images/<camera>   (N, h, w, 3) uint8   data.image_height x image_width (INTER_AREA), every camera
                                         of the store or those `data.cameras` names, in that order
  qpos (N, D), action (N, A) float32     raw values
  prev_index (N,) int64                  index of frame t - gap in the same episode (edge-padded)
  chunk_index (N, k) int64               t .. t+k-1, clamped to the episode's last frame
  chunk_is_pad (N, k) bool               True where t + j is past the episode's end
  episode_index (N,), frame_index (N,) int64
  meta/episode_ends (E,) int64
  stats/{qpos,action}_{mean,std}         float32, std clipped >= data.std_min (as ACT)
  stats/{qpos,action}_{min,max}          float32, per dim (Diffusion Policy's "limits")
  stats/delta_{mean,std,min,max}         float32, of a_{t+j} - qpos_t over every chunk entry
                                         (j < k, not padded): policies with `relative_dims`
  stats/qstep_{mean,std}                 float32, of qpos_t - qpos_{t-gap} over every frame:
                                         policies with `state_velocity`
  effort (N, E), stats/effort_{mean,std} float32, when the store has efforts: policies with
                                         `state_effort` (std clipped >= data.std_min)
  attrs: format, source_store, store_fingerprint, image sizes, correlation_camera, pair_gap,
         chunk_size, fps, cameras, joint_names, scenarios, std_min, ...
```

The pair (I_t, I_{t-gap}) of the correlation camera is `images[cam][t]` and
`images[cam][prev_index[t]]`: storing the index instead of a second copy of the frames halves
the cache and serves every camera.
Statistics are over all frames (as ACT); splits are chosen later, by episode, by the DataModule.
"""

from __future__ import annotations

import hashlib
import logging
import os
from pathlib import Path

import cv2
import numpy as np
import zarr
from tqdm import tqdm

from corract.config import DataConfig
from corract.data.atomic import atomic_dir
from corract.data.ingest import open_store
from corract.data.zarr_io import (
    FrameWriter,
    StoreFormatError,
    create_frames,
    open_checked,
    write_lowdim,
)

log = logging.getLogger(__name__)

PAIRS_FORMAT = "corract.pairs"
PAIRS_VERSION = 1
STATS_KEYS = ("qpos_mean", "qpos_std", "action_mean", "action_std")
# Added later: caches built before them lack these (load_stats then leaves them out).
LIMIT_KEYS = ("qpos_min", "qpos_max", "action_min", "action_max")
DELTA_KEYS = ("delta_mean", "delta_std", "delta_min", "delta_max")
STEP_KEYS = ("qstep_mean", "qstep_std")
EFFORT_KEYS = ("effort_mean", "effort_std")
# Floor on the qstep std. ACT's 0.01 floor would bury the signal: a held target drifting at
# 5 mm/s moves the joints about 0.001 rad a step at 10 Hz. This floor only guards constant dims.
STEP_STD_MIN = 1e-6


def pair_indices(episode_ends: np.ndarray, gap: int, chunk_size: int) -> dict[str, np.ndarray]:
    """Per-frame indices for pairs and action chunks from the episode boundaries.

    Returns:
        prev_index (N,), chunk_index (N, k), chunk_is_pad (N, k), episode_index (N,),
        frame_index (N,); int64 except chunk_is_pad (bool).
    """
    ends = np.asarray(episode_ends, dtype=np.int64)
    if ends.ndim != 1 or len(ends) == 0 or (np.diff(ends, prepend=0) <= 0).any():
        raise ValueError(f"episode_ends must be strictly increasing and positive, got {ends}")
    starts = np.concatenate([[0], ends[:-1]])
    lengths = ends - starts
    episode = np.repeat(np.arange(len(ends), dtype=np.int64), lengths)  # (N,)
    t = np.arange(ends[-1], dtype=np.int64)
    start_of, last_of = starts[episode], ends[episode] - 1
    prev = np.maximum(t - gap, start_of)  # edge padding at the episode start
    offsets = t[:, None] + np.arange(chunk_size, dtype=np.int64)[None, :]  # (N, k)
    is_pad = offsets > last_of[:, None]
    chunk = np.minimum(offsets, last_of[:, None])  # padded steps repeat the last action
    return {
        "prev_index": prev,
        "chunk_index": chunk,
        "chunk_is_pad": is_pad,
        "episode_index": episode,
        "frame_index": t - start_of,
    }


def mean_std(name: str, x: np.ndarray, std_min: float) -> dict[str, np.ndarray]:
    """`{name}_mean` and `{name}_std` per dim (population, float64 accumulation), std >= std_min
    (ACT's normaliser), as float32."""
    x = np.asarray(x, dtype=np.float64)
    return {
        f"{name}_mean": x.mean(axis=0).astype(np.float32),
        f"{name}_std": np.clip(x.std(axis=0), std_min, None).astype(np.float32),
    }


def compute_stats(qpos: np.ndarray, action: np.ndarray, std_min: float) -> dict[str, np.ndarray]:
    """Mean and std (population, float64 accumulation) of qpos and action, std >= std_min (ACT's
    normaliser), and their raw per-dim min and max (Diffusion Policy's "limits" normaliser; any
    floor on max - min is the policy's, see `policy.dp.limits_min_range`)."""
    out = {}
    for name, x in (("qpos", qpos), ("action", action)):
        x = np.asarray(x, dtype=np.float64)
        out |= mean_std(name, x, std_min)
        out[f"{name}_min"] = x.min(axis=0).astype(np.float32)
        out[f"{name}_max"] = x.max(axis=0).astype(np.float32)
    return out


def compute_delta_stats(
    qpos: np.ndarray,
    action: np.ndarray,
    chunk_index: np.ndarray,
    chunk_is_pad: np.ndarray,
    std_min: float,
    absolute: dict[str, np.ndarray],
) -> dict[str, np.ndarray]:
    """Statistics of the chunk actions relative to the sample's qpos, a_{t+j} - qpos_t (the
    targets of a policy with `relative_dims`), over every non-padded entry of every chunk.

    Dims of the action beyond the state's have no qpos to be relative to: their absolute
    statistics (`absolute`, from `compute_stats`) stand in: no policy can make them relative.
    """
    qpos, action = np.asarray(qpos, np.float64), np.asarray(action, np.float64)
    d = min(qpos.shape[1], action.shape[1])
    valid = ~np.asarray(chunk_is_pad, bool)  # (N, k)
    sums = np.zeros(action.shape[1])
    sq = np.zeros(action.shape[1])
    lo = np.full(action.shape[1], np.inf)
    hi = np.full(action.shape[1], -np.inf)
    count = 0
    for start in range(0, len(qpos), 4096):  # (n, k, A) blocks keep the memory small
        rows = slice(start, start + 4096)
        x = action[chunk_index[rows]]  # (n, k, A)
        x[..., :d] -= qpos[rows, None, :d]
        x = x[valid[rows]]  # (m, A)
        sums += x.sum(0)
        sq += (x * x).sum(0)
        lo, hi = np.minimum(lo, x.min(0, initial=np.inf)), np.maximum(hi, x.max(0, initial=-np.inf))
        count += len(x)
    mean = sums / count
    std = np.sqrt(np.maximum(sq / count - mean**2, 0.0))
    out = {
        "delta_mean": mean,
        "delta_std": np.clip(std, std_min, None),
        "delta_min": lo,
        "delta_max": hi,
    }
    for key, name in zip(DELTA_KEYS, ("mean", "std", "min", "max"), strict=True):
        out[key][d:] = absolute[f"action_{name}"][d:]
    return {k: v.astype(np.float32) for k, v in out.items()}


def compute_step_stats(qpos: np.ndarray, prev_index: np.ndarray) -> dict[str, np.ndarray]:
    """Mean and std of qpos_t - qpos_{t-gap} over every frame (zero at each episode's first
    `gap` frames, whose previous frame is edge-padded, as the training samples and the closed
    loop see them): the normaliser of `state_velocity`."""
    q = np.asarray(qpos, np.float64)
    step = q - q[np.asarray(prev_index)]  # (N, D)
    return {
        "qstep_mean": step.mean(0).astype(np.float32),
        "qstep_std": np.clip(step.std(0), STEP_STD_MIN, None).astype(np.float32),
    }


def resize_frames(frames: np.ndarray, height: int, width: int) -> np.ndarray:
    """(B, H, W, 3) uint8 -> (B, height, width, 3) with cv2.INTER_AREA (no-op at the same size)."""
    if frames.shape[1:3] == (height, width):
        return frames
    out = np.empty((len(frames), height, width, 3), dtype=np.uint8)
    for i, frame in enumerate(frames):
        out[i] = cv2.resize(frame, (width, height), interpolation=cv2.INTER_AREA)
    return out


def select_cameras(store: str | os.PathLike, available: list[str], cfg: DataConfig) -> list[str]:
    """The cameras the cache serves, in order: `data.cameras`, or every camera of the store in
    store order when it is null. A requested camera or the correlation camera missing from the
    store is an error naming the store, the setting and the store's cameras."""
    if cfg.cameras is None:
        cameras = list(available)
    else:
        missing = [c for c in cfg.cameras if c not in available]
        if missing:
            raise ValueError(
                f"{store}: attrs.cameras: camera(s) {missing} (data.cameras) not in the store; "
                f"its cameras: {available}"
            )
        cameras = list(cfg.cameras)
    if cfg.correlation_camera not in cameras:
        where = "the store's cameras" if cfg.cameras is None else "data.cameras"
        raise ValueError(
            f"{store}: attrs.cameras: the correlation camera {cfg.correlation_camera!r} "
            f"(data.correlation_camera) is not among {where} {cameras}; the store has {available}"
        )
    return cameras


def check_cache_settings(pairs_path: str | os.PathLike, cfg: DataConfig) -> None:
    """The cache was built with these camera settings (else: rebuild it with `corract data
    pairs`): its correlation camera, and its cameras when `data.cameras` names them."""
    attrs = dict(open_pairs(pairs_path).attrs)
    if attrs["correlation_camera"] != cfg.correlation_camera:
        raise ValueError(
            f"{pairs_path}: attrs.correlation_camera: built for {attrs['correlation_camera']!r}, "
            f"but data.correlation_camera is {cfg.correlation_camera!r}; rebuild it with "
            "`corract data pairs`"
        )
    if cfg.cameras is not None and list(attrs["cameras"]) != list(cfg.cameras):
        raise ValueError(
            f"{pairs_path}: attrs.cameras: built with {attrs['cameras']}, but data.cameras is "
            f"{list(cfg.cameras)}; rebuild it with `corract data pairs`"
        )


def _fingerprint(store_attrs: dict) -> str:
    h = hashlib.sha256()
    for src in store_attrs.get("sources", []):
        h.update(f"{src['name']}:{src['sha256']}\n".encode())
    return h.hexdigest()


def build_pairs(
    store: str | os.PathLike, out: str | os.PathLike, cfg: DataConfig, progress: bool = True
) -> Path:
    """Build the pair cache at `out` (atomically) from an episode store with settings `cfg`."""
    src = open_store(store)
    attrs = dict(src.attrs)
    cameras = select_cameras(store, list(attrs["cameras"]), cfg)
    ends = src["meta/episode_ends"][:]
    n = int(ends[-1])
    idx = pair_indices(ends, cfg.pair_gap, cfg.chunk_size)
    qpos = src["data/qpos"][:]
    action = src["data/action"][:]
    stats = compute_stats(qpos, action, cfg.std_min)
    stats |= compute_delta_stats(
        qpos, action, idx["chunk_index"], idx["chunk_is_pad"], cfg.std_min, stats
    )
    stats |= compute_step_stats(qpos, idx["prev_index"])
    # joint and finger efforts: optional in a store (foreign recordings may lack them)
    effort = src["data/effort"][:] if "data/effort" in src else None
    if effort is not None:
        stats |= mean_std("effort", effort, cfg.std_min)
    h, w = cfg.image_height, cfg.image_width

    out = Path(out)
    with atomic_dir(out) as tmp:
        root = zarr.open_group(str(tmp), mode="w", zarr_format=3)
        write_lowdim(root, "qpos", qpos)
        write_lowdim(root, "action", action)
        if effort is not None:
            write_lowdim(root, "effort", effort)
        for name, arr in idx.items():
            write_lowdim(root, name, arr)
        write_lowdim(root, "meta/episode_ends", ends.astype(np.int64))
        for name, arr in stats.items():
            write_lowdim(root, f"stats/{name}", arr)
        bar = tqdm(total=n * len(cameras), desc="pairs frames", disable=not progress)
        for cam in cameras:
            source = src[f"data/images/{cam}"]
            writer = FrameWriter(create_frames(root, f"images/{cam}", n, (h, w, 3)))
            step = source.shards[0] if source.shards else 256
            for start in range(0, n, step):
                block = source[start : start + step]  # (<=step, H, W, 3)
                writer.append(resize_frames(block, h, w))
                bar.update(len(block))
            writer.close()
        bar.close()
        root.attrs.update(
            {
                "source_store": str(store),
                "store_fingerprint": _fingerprint(attrs),
                "source_image_shapes": attrs["image_shapes"],
                "image_height": h,
                "image_width": w,
                "correlation_camera": cfg.correlation_camera,
                "pair_gap": cfg.pair_gap,
                "chunk_size": cfg.chunk_size,
                "std_min": cfg.std_min,
                "fps": attrs["fps"],
                "cameras": cameras,
                "store_cameras": list(attrs["cameras"]),
                "joint_names": attrs["joint_names"],
                "state_dim": attrs["state_dim"],
                "action_dim": attrs["action_dim"],
                "n_frames": n,
                "n_episodes": len(ends),
                "scenarios": attrs.get("scenarios", []),
                "sim": attrs.get("sim"),
            }
        )
        root.attrs.update({"format": PAIRS_FORMAT, "format_version": PAIRS_VERSION})
    log.info("pairs: %d frames of %d episodes at %dx%d -> %s", n, len(ends), h, w, out)
    return out


def open_pairs(path: str | os.PathLike) -> zarr.Group:
    """Open a complete pair cache (refuses missing, half-written or foreign folders)."""
    return open_checked(path, PAIRS_FORMAT, PAIRS_VERSION, "pairs")


def load_stats(pairs_path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Normalisation statistics stored with a pair cache (float32): qpos/action mean and std, and
    min, max, the delta, qstep and effort statistics where the cache has them.

    A cache built before min/max (or the delta or qstep statistics) were stored has only mean
    and std: it still loads (absolute ACT and corract need nothing else); Diffusion Policy, or a
    policy with `relative_dims`, `state_velocity` or `state_effort`, then refuses it with an
    error saying to rebuild it (`corract data pairs`).
    A cache without mean or std is not a pair cache: a clear error.
    """
    group = open_pairs(pairs_path)
    missing = [key for key in STATS_KEYS if f"stats/{key}" not in group]
    if missing:
        raise StoreFormatError(
            f"{pairs_path}: stats: missing {missing}; rebuild it with `corract data pairs`"
        )
    keys = STATS_KEYS + tuple(
        k for k in LIMIT_KEYS + DELTA_KEYS + STEP_KEYS + EFFORT_KEYS if f"stats/{k}" in group
    )
    return {key: group[f"stats/{key}"][:] for key in keys}
