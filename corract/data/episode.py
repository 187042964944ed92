"""One demonstration episode as an HDF5 file in ACT's layout: write, read, validate.

Layout (ACT `record_sim_episodes.py`, PIPER forks with 7 values per arm):

```
episode_000000.hdf5
  /observations/qpos    (T, D) float32
  /observations/qvel    (T, D) float32     optional for foreign recordings
  /observations/effort  (T, D) float32     optional for foreign recordings
  /observations/images/<camera>  (T, H, W, 3) uint8, chunked (1, H, W, 3), gzip
  /action               (T, A) float32
  attrs: fps, sim, scenario (JSON), seed, success, relaxed_success, camera_names (JSON),
         joint_names (JSON, ours only)
```

Files written by other tools (a real robot's ACT recordings) may lack `fps` (ingest takes it from
the command line then), `scenario`, `seed`, the success flags, `camera_names` (taken from the image
datasets then), `qvel` or `effort`; every array that is present is checked.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from corract.data.atomic import atomic_file

EPISODE_GLOB = "episode_*.hdf5"
STATE_FIELDS = ("qpos", "qvel", "effort")  # under /observations
OPTIONAL_FIELDS = ("qvel", "effort")
IMAGE_COMPRESSION = "gzip"  # level 4 (h5py's default)


def episode_name(index: int) -> str:
    """File name of episode `index` (ACT's `episode_{i}` with zero padding so names sort)."""
    return f"episode_{index:06d}.hdf5"


class EpisodeError(ValueError):
    """An episode file breaks the layout; the message names the file, the field and the rule."""

    def __init__(self, path: str | os.PathLike, field: str, msg: str) -> None:
        self.path = str(path)
        self.field = field
        self.msg = msg
        super().__init__(f"{self.path}: {field}: {msg}")

    def __reduce__(self) -> tuple[Any, ...]:  # picklable across worker processes
        return (type(self), (self.path, self.field, self.msg))


@dataclass(frozen=True)
class EpisodeInfo:
    """What validation learned about one episode file (no arrays)."""

    path: str
    length: int
    state_dim: int
    action_dim: int
    cameras: tuple[str, ...]
    image_shapes: dict[str, tuple[int, int]]  # camera -> (H, W)
    fps: float | None
    fields: tuple[str, ...]  # the state fields present, in STATE_FIELDS order
    sim: bool | None = None
    scenario: dict[str, Any] | None = None
    seed: int | None = None
    success: bool | None = None
    relaxed_success: bool | None = None
    joint_names: tuple[str, ...] | None = None


@dataclass
class Episode:
    """An episode's arrays; `qvel`/`effort` are None when the file has none."""

    info: EpisodeInfo
    qpos: np.ndarray
    action: np.ndarray
    images: dict[str, np.ndarray] = field(default_factory=dict)
    qvel: np.ndarray | None = None
    effort: np.ndarray | None = None


def write_episode(
    path: str | os.PathLike,
    *,
    qpos: np.ndarray,
    action: np.ndarray,
    images: Mapping[str, np.ndarray],
    fps: float,
    qvel: np.ndarray | None = None,
    effort: np.ndarray | None = None,
    sim: bool = True,
    scenario: Mapping[str, Any] | None = None,
    seed: int | None = None,
    success: bool | None = None,
    relaxed_success: bool | None = None,
    joint_names: tuple[str, ...] | list[str] | None = None,
) -> Path:
    """Write one episode in ACT's layout, atomically (temporary file, then rename).

    The result is validated before it is renamed into place, so this never leaves a file that
    `validate_episode` rejects.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path) as tmp:
        with h5py.File(tmp, "w", track_order=True) as f:
            f.attrs["fps"] = float(fps)
            f.attrs["sim"] = bool(sim)
            f.attrs["camera_names"] = json.dumps(list(images))
            if scenario is not None:
                f.attrs["scenario"] = json.dumps(scenario, sort_keys=True)
            for key, value in (
                ("seed", seed),
                ("success", success),
                ("relaxed_success", relaxed_success),
            ):
                if value is not None:
                    f.attrs[key] = value
            if joint_names is not None:
                f.attrs["joint_names"] = json.dumps(list(joint_names))
            obs = f.create_group("observations")
            for name, arr in (("qpos", qpos), ("qvel", qvel), ("effort", effort)):
                if arr is not None:
                    obs.create_dataset(
                        name, data=np.asarray(arr, dtype=np.float32), track_times=False
                    )
            grp = obs.create_group("images")
            for cam, frames in images.items():
                frames = np.asarray(frames)
                per_frame = frames.ndim == 4 and len(frames) > 0
                grp.create_dataset(
                    cam,
                    data=frames,
                    chunks=(1, *frames.shape[1:]) if per_frame else None,
                    # gzip (standard HDF5, read transparently by h5py/ACT): rendered frames
                    # shrink ~14x, at ~0.4 ms per frame to write
                    compression=IMAGE_COMPRESSION if per_frame else None,
                    track_times=False,
                )
            f.create_dataset("action", data=np.asarray(action, dtype=np.float32), track_times=False)
        validate_episode(tmp, display_path=path)
    return path


def _attr(f: h5py.File, key: str) -> Any:
    value = f.attrs.get(key)
    if isinstance(value, bytes):
        value = value.decode()
    if isinstance(value, np.generic):
        value = value.item()
    return value


def _json_attr(f: h5py.File, key: str, shown: str) -> Any:
    value = _attr(f, key)
    if value is None:
        return None
    try:
        return json.loads(value)
    except (TypeError, json.JSONDecodeError):
        raise EpisodeError(
            shown, f"attrs.{key}", f"expected a JSON string, got {value!r}"
        ) from None


def _check_numeric(shown: str, name: str, arr: np.ndarray, length: int | None) -> None:
    if arr.ndim != 2:
        raise EpisodeError(shown, name, f"expected 2 dimensions (T, D), got shape {arr.shape}")
    if arr.dtype.kind != "f":
        raise EpisodeError(shown, name, f"expected a float dtype (float32), got {arr.dtype}")
    if length is not None and arr.shape[0] != length:
        raise EpisodeError(
            shown, name, f"expected {length} time steps (as /observations/qpos), got {arr.shape[0]}"
        )
    bad = ~np.isfinite(arr)
    if bad.any():
        t, j = np.argwhere(bad)[0]
        raise EpisodeError(
            shown,
            name,
            f"expected finite values, found {int(bad.sum())} NaN/Inf (first at [{t}, {j}])",
        )


def _load(path: Path, shown: str, arrays: bool) -> Episode:
    """Open, check and (optionally) load every array of one episode file."""
    if not path.is_file():
        raise EpisodeError(shown, "file", "no such file")
    try:
        f = h5py.File(path, "r")
    except OSError as err:
        raise EpisodeError(
            shown, "file", f"not a readable HDF5 file (truncated or corrupt?): {err}"
        ) from None
    try:
        with f:
            return _load_open(f, shown, arrays)
    except (OSError, KeyError, RuntimeError) as err:  # h5py raises these on damaged data blocks
        raise EpisodeError(shown, "file", f"damaged HDF5 data (truncated?): {err}") from None


def _load_open(f: h5py.File, shown: str, arrays: bool) -> Episode:
    if "observations/qpos" not in f:
        raise EpisodeError(shown, "/observations/qpos", "missing (required, shape (T, D) float32)")
    if "action" not in f:
        raise EpisodeError(shown, "/action", "missing (required, shape (T, A) float32)")
    qpos = f["observations/qpos"][()]
    _check_numeric(shown, "/observations/qpos", qpos, None)
    length = qpos.shape[0]
    if length == 0:
        raise EpisodeError(shown, "/observations/qpos", "expected at least one time step, got 0")
    state = {"qpos": qpos}
    for name in OPTIONAL_FIELDS:
        key = f"observations/{name}"
        if key in f:
            state[name] = f[key][()]
            _check_numeric(shown, f"/{key}", state[name], length)
            if state[name].shape[1] != qpos.shape[1]:
                raise EpisodeError(
                    shown,
                    f"/{key}",
                    f"expected {qpos.shape[1]} columns (as qpos), got {state[name].shape[1]}",
                )
    action = f["action"][()]
    _check_numeric(shown, "/action", action, length)

    if "observations/images" not in f or not len(f["observations/images"]):
        raise EpisodeError(shown, "/observations/images", "missing (at least one camera required)")
    img_grp = f["observations/images"]
    declared = _json_attr(f, "camera_names", shown)
    cameras = tuple(declared) if declared is not None else tuple(sorted(img_grp))
    for cam in cameras:
        if cam not in img_grp:
            raise EpisodeError(
                shown,
                f"/observations/images/{cam}",
                f"missing (attrs.camera_names lists {list(cameras)})",
            )
    extra = sorted(set(img_grp) - set(cameras))
    if extra:
        raise EpisodeError(
            shown, "/observations/images", f"cameras {extra} not in attrs.camera_names"
        )
    images: dict[str, np.ndarray] = {}
    shapes: dict[str, tuple[int, int]] = {}
    for cam in cameras:
        ds = img_grp[cam]
        where = f"/observations/images/{cam}"
        if ds.ndim != 4 or ds.shape[-1] != 3:
            raise EpisodeError(shown, where, f"expected shape (T, H, W, 3), got {ds.shape}")
        if ds.dtype != np.uint8:
            raise EpisodeError(shown, where, f"expected dtype uint8, got {ds.dtype}")
        if ds.shape[0] != length:
            raise EpisodeError(
                shown,
                where,
                f"expected {length} time steps (as /observations/qpos), got {ds.shape[0]}",
            )
        shapes[cam] = (int(ds.shape[1]), int(ds.shape[2]))
        if arrays:
            images[cam] = ds[()]

    fps = _attr(f, "fps")
    if fps is not None and (not isinstance(fps, int | float) or isinstance(fps, bool) or fps <= 0):
        raise EpisodeError(shown, "attrs.fps", f"expected a positive number, got {fps!r}")
    joint_names = _json_attr(f, "joint_names", shown)
    if joint_names is not None and len(joint_names) != qpos.shape[1]:
        raise EpisodeError(
            shown,
            "attrs.joint_names",
            f"expected {qpos.shape[1]} names (qpos columns), got {len(joint_names)}",
        )
    opt_bool = lambda key: None if _attr(f, key) is None else bool(_attr(f, key))
    seed = _attr(f, "seed")
    info = EpisodeInfo(
        path=shown,
        length=length,
        state_dim=int(qpos.shape[1]),
        action_dim=int(action.shape[1]),
        cameras=cameras,
        image_shapes=shapes,
        fps=None if fps is None else float(fps),
        fields=tuple(k for k in STATE_FIELDS if k in state),
        sim=opt_bool("sim"),
        scenario=_json_attr(f, "scenario", shown),
        seed=None if seed is None else int(seed),
        success=opt_bool("success"),
        relaxed_success=opt_bool("relaxed_success"),
        joint_names=None if joint_names is None else tuple(joint_names),
    )
    return Episode(info, qpos, action, images, state.get("qvel"), state.get("effort"))


def validate_episode(
    path: str | os.PathLike, display_path: str | os.PathLike | None = None
) -> EpisodeInfo:
    """Check one episode file against the layout; raise `EpisodeError` on the first problem.

    Checks: readable HDF5; qpos/action present, 2-D, float, finite, non-empty; qvel/effort (when
    present) likewise with qpos's shape; every camera of `camera_names` present, (T, H, W, 3) uint8;
    every array has qpos's length; fps positive when present.
    """
    return _load(Path(path), str(display_path or path), arrays=False).info


def read_episode(path: str | os.PathLike) -> Episode:
    """Read and validate one episode file (all arrays in memory)."""
    return _load(Path(path), str(path), arrays=True)
