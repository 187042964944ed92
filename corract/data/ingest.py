"""Episodes (ACT-layout HDF5 files, or LeRobotDataset v3 folders: corract/data/lerobot.py) -> one
Zarr v3 store in diffusion_policy's ReplayBuffer layout.

```
STORE.zarr/
  data/qpos, data/qvel, data/effort  (N, D) float32   (qvel/effort when the episodes have them)
  data/action                        (N, A) float32
  data/images/<camera>               (N, H, W, 3) uint8, one frame per chunk, sharded
  meta/episode_ends                  (E,) int64, data length == episode_ends[-1]
  attrs: format, format_version, fps, cameras, image_shapes, joint_names, state_dim, action_dim,
         fields, episode_lengths, sources [{name, sha256, frames, seed, success, ...}],
         source_format (hdf5 | lerobot), scenarios (the distinct scenario specs), sim
```

Every episode is validated (and checked against the first one) before anything is written; the
store is built under a temporary name and renamed into place, attributes last.
"""

from __future__ import annotations

import hashlib
import logging
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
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


@dataclass
class StoreEpisode:
    """One validated episode as the store writer reads it, whatever it came from.

    `lowdim()` returns qpos and action (and qvel / effort for the fields `info.fields` names),
    (T, D) float; `frames(camera, block)` yields the camera's frames in order, in blocks of at
    most `block` (b, H, W, 3) uint8; `source` is its entry of the store's `sources` attribute.
    """

    info: EpisodeInfo
    source: dict[str, Any]
    lowdim: Callable[[], dict[str, np.ndarray]]
    frames: Callable[[str, int], Iterator[np.ndarray]]


FORMATS = ("auto", "hdf5", "lerobot")


def is_lerobot_dataset(path: str | os.PathLike) -> bool:
    """A folder with meta/info.json (a LeRobotDataset; its version is checked when read)."""
    return Path(path).is_dir() and (Path(path) / "meta" / "info.json").is_file()


def detect_format(sources: Iterable[str | os.PathLike]) -> str:
    """'lerobot' when every source is a folder with meta/info.json, else 'hdf5'."""
    sources = [Path(s) for s in sources]
    kinds = [is_lerobot_dataset(p) for p in sources]
    if any(kinds) and not all(kinds):
        other = sources[kinds.index(False)]
        raise EpisodeError(
            other, "format", "not a LeRobot dataset (no meta/info.json), unlike the other sources"
        )
    return "lerobot" if kinds and all(kinds) else "hdf5"


def hdf5_episodes(
    sources: Iterable[str | os.PathLike], progress: bool = True
) -> list[StoreEpisode]:
    """Every ACT-layout episode file of `sources`, validated (nothing read beyond the checks)."""
    files = expand_sources(sources)
    out = []
    for p in tqdm(files, desc="validate", disable=not progress):
        info = validate_episode(p)
        source = {
            "name": p.name,
            "sha256": sha256(p),
            "frames": info.length,
            "seed": info.seed,
            "success": info.success,
            "relaxed_success": info.relaxed_success,
        }
        out.append(
            StoreEpisode(
                info,
                source,
                lowdim=lambda p=p: read_episode_lowdim(p),
                frames=lambda cam, block, p=p: _hdf5_frames(p, cam, block),
            )
        )
    return out


def ingest(
    sources: Iterable[str | os.PathLike],
    out: str | os.PathLike,
    fps: float | None = None,
    progress: bool = True,
    fmt: str = "auto",
) -> Path:
    """Validate every episode, then write the store at `out` atomically.

    Args:
        sources: episode files or folders of `*.hdf5` (ACT's layout), or LeRobotDataset v3
            folders (`meta/info.json`, see corract/data/lerobot.py).
        out: the store path (by convention `*.zarr`); replaced if it exists.
        fps: frame rate for files without an `fps` attribute (must agree with those that have it).
        progress: show a progress bar.
        fmt: "hdf5", "lerobot", or "auto" (LeRobot when every source has meta/info.json).

    Raises:
        EpisodeError: naming the file and field of the first problem; nothing is written then.
    """
    sources = list(sources)
    if fmt not in FORMATS:
        raise ValueError(f"format: expected one of {FORMATS}, got {fmt!r}")
    if fmt == "auto":
        fmt = detect_format(sources)
    if fmt == "lerobot":
        from corract.data.lerobot import lerobot_episodes

        with lerobot_episodes(sources, progress) as episodes:
            return write_store(episodes, out, fps, progress, source_format="lerobot")
    return write_store(hdf5_episodes(sources, progress), out, fps, progress, source_format="hdf5")


def write_store(
    episodes: Sequence[StoreEpisode],
    out: str | os.PathLike,
    fps: float | None = None,
    progress: bool = True,
    source_format: str = "hdf5",
) -> Path:
    """Check the episodes against each other, then write the store at `out` atomically."""
    if not episodes:
        raise EpisodeError("<sources>", "file", "no episodes given")
    infos = [ep.info for ep in episodes]
    fps_value = _check_consistent(infos, fps)
    ref = infos[0]
    lengths = np.array([i.length for i in infos], dtype=np.int64)
    ends = np.cumsum(lengths)  # (E,)
    n = int(ends[-1])
    scenarios: list[dict[str, Any]] = []
    for info in infos:
        if info.scenario is not None and info.scenario not in scenarios:
            scenarios.append(info.scenario)

    out = Path(out)
    with atomic_dir(out) as tmp:
        root = zarr.open_group(str(tmp), mode="w", zarr_format=3)
        # Low-dimensional arrays: small, concatenated in memory.
        lowdim = [ep.lowdim() for ep in episodes]
        for name in ("qpos", *(f for f in ref.fields if f != "qpos"), "action"):
            data = np.concatenate([ep[name] for ep in lowdim]).astype(np.float32)  # (N, D)
            write_lowdim(root, f"data/{name}", data)
        write_lowdim(root, "meta/episode_ends", ends)
        bar = tqdm(total=n * len(ref.cameras), desc="ingest frames", disable=not progress)
        for cam in ref.cameras:
            h, w = ref.image_shapes[cam]
            writer = FrameWriter(create_frames(root, f"data/images/{cam}", n, (h, w, 3)))
            for ep in episodes:
                got = 0
                for block in ep.frames(cam, max(1, writer.shard)):
                    writer.append(block)
                    got += len(block)
                    bar.update(len(block))
                if got != ep.info.length:  # a reader's own checks should have said why
                    raise EpisodeError(
                        ep.info.path,
                        f"images/{cam}",
                        f"expected {ep.info.length} frames, got {got}",
                    )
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
                "n_episodes": len(episodes),
                "episode_lengths": lengths.tolist(),
                "sources": [ep.source for ep in episodes],
                "source_format": source_format,
                "scenarios": scenarios,
                "sim": ref.sim,
            }
        )
        root.attrs.update({"format": STORE_FORMAT, "format_version": STORE_VERSION})
    log.info(
        "ingest: %d episodes, %d frames, cameras %s -> %s",
        len(episodes),
        n,
        list(ref.cameras),
        out,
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


def _hdf5_frames(path: Path, cam: str, block: int) -> Iterator[np.ndarray]:
    try:
        with h5py.File(path, "r") as f:
            ds = f[f"observations/images/{cam}"]
            for start in range(0, ds.shape[0], block):
                yield ds[start : start + block]  # (<=block, H, W, 3)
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


__all__ = [
    "FORMATS",
    "STORE_FORMAT",
    "StoreEpisode",
    "detect_format",
    "expand_sources",
    "hdf5_episodes",
    "ingest",
    "open_store",
    "write_store",
]
