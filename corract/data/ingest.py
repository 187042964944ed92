"""ACT-layout HDF5 episodes -> one Zarr v3 store in diffusion_policy's ReplayBuffer layout.

```
STORE.zarr/
  data/qpos, data/qvel, data/effort  (N, D) float32   (qvel/effort when the episodes have them)
  data/action                        (N, A) float32
  data/images/<camera>               (N, H, W, 3) uint8, one frame per chunk, sharded
  meta/episode_ends                  (E,) int64, data length == episode_ends[-1]
  attrs: format, format_version, fps, cameras, image_shapes, joint_names, state_dim, action_dim,
         fields, episode_lengths, sources [{name, sha256, frames, seed, success, ...}],
         scenarios (the distinct scenario specs), sim
```

Every episode is validated (and checked against the first one) before anything is written; the
store is built under a temporary name and renamed into place, attributes last.
"""

from __future__ import annotations

import hashlib
import logging
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import zarr
from tqdm import tqdm

from corract.data.atomic import atomic_dir
from corract.data.episode import EPISODE_GLOB, EpisodeError, EpisodeInfo, validate_episode
from corract.data.zarr_io import FrameWriter, create_frames, open_checked, write_lowdim

log = logging.getLogger(__name__)

STORE_FORMAT = "corract.episodes"
STORE_VERSION = 1


def expand_sources(sources: Iterable[str | os.PathLike]) -> list[Path]:
    """Files as given, folders as their sorted `*.hdf5`; duplicates dropped, order kept."""
    out: list[Path] = []
    for src in sources:
        p = Path(src)
        if p.is_dir():
            files = sorted(q for q in p.glob("*.hdf5") if not q.name.startswith("."))
            if not files:
                raise EpisodeError(
                    p, "folder", f"no *.hdf5 episode files (expected {EPISODE_GLOB})"
                )
            out.extend(files)
        elif p.is_file():
            out.append(p)
        else:
            raise EpisodeError(p, "file", "no such file or folder")
    seen: set[Path] = set()
    unique = []
    for p in out:
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(p)
    if not unique:
        raise EpisodeError("<sources>", "file", "no episode files given")
    return unique


def _check_consistent(infos: Sequence[EpisodeInfo], fps: float | None) -> float:
    """Every episode must match the first in cameras, image sizes, dims, fields and fps."""
    ref = infos[0]
    for info in infos[1:]:
        checks = [
            ("attrs.camera_names", list(info.cameras), list(ref.cameras)),
            ("/observations/qpos", f"{info.state_dim} columns", f"{ref.state_dim} columns"),
            ("/action", f"{info.action_dim} columns", f"{ref.action_dim} columns"),
            ("/observations", list(info.fields), list(ref.fields)),
        ]
        for name, got, want in checks:
            if got != want:
                raise EpisodeError(info.path, name, f"expected {want} (as {ref.path}), got {got}")
        for cam in ref.cameras:
            if info.image_shapes[cam] != ref.image_shapes[cam]:
                h, w = ref.image_shapes[cam]
                raise EpisodeError(
                    info.path,
                    f"/observations/images/{cam}",
                    f"expected frames of {h}x{w} (as {ref.path}), got "
                    f"{info.image_shapes[cam][0]}x{info.image_shapes[cam][1]}",
                )
    for info in infos:
        if info.fps is None and fps is None:
            raise EpisodeError(info.path, "attrs.fps", "missing; pass --fps for files without it")
        want = fps if fps is not None else ref.fps
        if info.fps is not None and abs(info.fps - want) > 1e-9:
            raise EpisodeError(
                info.path, "attrs.fps", f"expected {want} (as the others), got {info.fps}"
            )
    return float(fps if fps is not None else ref.fps)  # type: ignore[arg-type]


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _joint_names(ref: EpisodeInfo) -> list[str]:
    """The episodes' own names (the recorder writes the simulator's), else q0 .. q{D-1}."""
    if ref.joint_names is not None:
        return list(ref.joint_names)
    return [f"q{i}" for i in range(ref.state_dim)]


def ingest(
    sources: Iterable[str | os.PathLike],
    out: str | os.PathLike,
    fps: float | None = None,
    progress: bool = True,
) -> Path:
    """Validate every episode, then write the store at `out` atomically.

    Args:
        sources: episode files or folders of `*.hdf5`.
        out: the store path (by convention `*.zarr`); replaced if it exists.
        fps: frame rate for files without an `fps` attribute (must agree with those that have it).
        progress: show a progress bar.

    Raises:
        EpisodeError: naming the file and field of the first problem; nothing is written then.
    """
    files = expand_sources(sources)
    infos = [validate_episode(p) for p in tqdm(files, desc="validate", disable=not progress)]
    fps_value = _check_consistent(infos, fps)
    ref = infos[0]
    lengths = np.array([i.length for i in infos], dtype=np.int64)
    ends = np.cumsum(lengths)  # (E,)
    n = int(ends[-1])
    sources_attr = []
    for p, info in zip(files, infos, strict=True):
        sources_attr.append(
            {
                "name": p.name,
                "sha256": sha256(p),
                "frames": info.length,
                "seed": info.seed,
                "success": info.success,
                "relaxed_success": info.relaxed_success,
            }
        )
    scenarios: list[dict[str, Any]] = []
    for info in infos:
        if info.scenario is not None and info.scenario not in scenarios:
            scenarios.append(info.scenario)

    out = Path(out)
    with atomic_dir(out) as tmp:
        root = zarr.open_group(str(tmp), mode="w", zarr_format=3)
        # Low-dimensional arrays: small, concatenated in memory.
        episodes = [read_episode_lowdim(p) for p in files]
        for name in ("qpos", *(f for f in ref.fields if f != "qpos"), "action"):
            data = np.concatenate([ep[name] for ep in episodes]).astype(np.float32)  # (N, D)
            write_lowdim(root, f"data/{name}", data)
        write_lowdim(root, "meta/episode_ends", ends)
        bar = tqdm(total=n * len(ref.cameras), desc="ingest frames", disable=not progress)
        for cam in ref.cameras:
            h, w = ref.image_shapes[cam]
            writer = FrameWriter(create_frames(root, f"data/images/{cam}", n, (h, w, 3)))
            for p in files:
                _copy_frames(p, cam, writer, bar)
            writer.close()
        bar.close()
        # Attributes last: their presence marks a complete store.
        root.attrs.update(
            {
                "fps": fps_value,
                "cameras": list(ref.cameras),
                "image_shapes": {c: list(s) for c, s in ref.image_shapes.items()},
                "joint_names": _joint_names(ref),
                "state_dim": ref.state_dim,
                "action_dim": ref.action_dim,
                "fields": list(ref.fields),
                "n_frames": n,
                "n_episodes": len(files),
                "episode_lengths": lengths.tolist(),
                "sources": sources_attr,
                "scenarios": scenarios,
                "sim": ref.sim,
            }
        )
        root.attrs.update({"format": STORE_FORMAT, "format_version": STORE_VERSION})
    log.info(
        "ingest: %d episodes, %d frames, cameras %s -> %s", len(files), n, list(ref.cameras), out
    )
    return out


def read_episode_lowdim(path: Path) -> dict[str, np.ndarray]:
    """The non-image arrays of one (already validated) episode."""
    with h5py.File(path, "r") as f:
        out = {"qpos": f["observations/qpos"][()], "action": f["action"][()]}
        for name in ("qvel", "effort"):
            if f"observations/{name}" in f:
                out[name] = f[f"observations/{name}"][()]
    return out


def _copy_frames(path: Path, cam: str, writer: FrameWriter, bar: tqdm) -> None:
    try:
        with h5py.File(path, "r") as f:
            ds = f[f"observations/images/{cam}"]
            step = max(1, writer.shard)
            for start in range(0, ds.shape[0], step):
                block = ds[start : start + step]  # (<=step, H, W, 3)
                writer.append(block)
                bar.update(len(block))
    except OSError as err:
        raise EpisodeError(
            path, f"/observations/images/{cam}", f"unreadable frames: {err}"
        ) from None


def open_store(path: str | os.PathLike) -> zarr.Group:
    """Open a complete episode store (refuses missing, half-written or foreign folders)."""
    group = open_checked(path, STORE_FORMAT, STORE_VERSION, "ingest")
    ends = group["meta/episode_ends"][:]
    for name, arr in group["data"].arrays():
        if arr.shape[0] != ends[-1]:
            raise ValueError(f"{path}: data/{name}: expected {ends[-1]} rows, got {arr.shape[0]}")
    return group


__all__ = ["STORE_FORMAT", "expand_sources", "ingest", "open_store"]
