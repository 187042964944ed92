"""LeRobotDataset v3 folders -> the episode store (the same arrays and attributes as HDF5 ingest).

Read as documented by huggingface/lerobot (`CODEBASE_VERSION = "v3.0"`); nothing of lerobot is
imported:

```
DATASET/
  meta/info.json     codebase_version "v3.x", fps, features {key: {dtype, shape, names}},
                     data_path and video_path (templates with chunk_index, file_index, video_key)
  meta/episodes/chunk-*/file-*.parquet
                     a row per episode: episode_index, length, data/chunk_index, data/file_index,
                     videos/<key>/{chunk_index, file_index, from_timestamp, to_timestamp}, tasks
  data/chunk-000/file-000.parquet
                     a row per frame: observation.state, action, timestamp, frame_index,
                     episode_index, ... (several episodes per file)
  videos/<key>/chunk-000/file-000.mp4
                     several episodes back to back; episode e spans [from_timestamp, to_timestamp)
```

Mapping: `observation.state` -> qpos, `action` -> action, `observation.velocity` /
`observation.effort` -> qvel / effort (when present, with the state's shape); every feature of
dtype `video` is a camera named after its key (`observation.images.cam_high` -> `cam_high`), in
the order of `features`. `meta/stats.json` and `meta/tasks.parquet` are not needed (the pairs
stage computes its own statistics); an episode's `tasks` go to its `sources` entry.

Frame i of an episode is the video frame at from_timestamp + timestamp_i, as LeRobot queries it,
i.e. frame number round((from_timestamp + timestamp_i) * fps) of the file. Videos are decoded in
order by ffmpeg (imageio-ffmpeg's binary: AV1 - LeRobot's default -, h264, hevc, ...) with
frames counted from 0 at the dataset's constant rate, as LeRobot writes them; episodes of one
file are read in one pass when they are stored in order.

Checked before anything is written: the version, fps, features (state and action vectors, video
shapes, no frames stored inside the parquet files), the episodes tables, every data row (count,
frame_index, timestamps regular at 1/fps, finite values), every video file's presence, frame size,
rate and duration against its episodes. While frames are copied, a video that ends before an
episode's last frame is an error naming the file, the episode and the frame. Every error names
the file and the field and says what was expected; no store is left behind.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import os
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
from tqdm import tqdm

from corract.data.episode import EpisodeError, EpisodeInfo, _check_numeric
from corract.data.ingest import StoreEpisode, is_lerobot_dataset, sha256
from corract.data.video_read import VideoCursor, probe_video

STATE, ACTION = "observation.state", "action"
OPTIONAL = {"qvel": "observation.velocity", "effort": "observation.effort"}
FRAME_COLUMNS = ("timestamp", "frame_index", "episode_index")
TIMESTAMP_TOL_S = 1e-4  # LeRobot's default tolerance_s
EPISODES_GLOB = "chunk-*/file-*.parquet"


def camera_name(key: str) -> str:
    """`observation.images.cam_high` -> `cam_high` (any other video key: minus `observation.`)."""
    for prefix in ("observation.images.", "observation."):
        if key.startswith(prefix) and len(key) > len(prefix):
            return key[len(prefix) :]
    return key


def _names(feature: dict[str, Any], dim: int) -> tuple[str, ...] | None:
    """Joint names of a vector feature: `names` as a list, or a dict holding one list."""
    names = feature.get("names")
    if isinstance(names, dict) and len(names) == 1:
        names = next(iter(names.values()))
    if isinstance(names, list) and len(names) == dim and all(isinstance(n, str) for n in names):
        return tuple(names)
    return None


class _Info:
    """meta/info.json, checked."""

    def __init__(self, root: Path) -> None:
        self.root = root
        path = self.path = root / "meta" / "info.json"
        try:
            info = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise EpisodeError(path, "file", f"not a readable JSON file: {err}") from None
        if not isinstance(info, dict):
            raise EpisodeError(path, "file", "expected a JSON object")
        version = info.get("codebase_version")
        if not (isinstance(version, str) and version.startswith("v3.")):
            hint = ""
            if isinstance(version, str) and version.startswith("v2"):
                hint = " (convert it with lerobot's convert_dataset_v21_to_v30 first)"
            raise EpisodeError(
                path,
                "codebase_version",
                f"expected v3.x (LeRobotDataset v3), got {version!r}{hint}",
            )
        fps = info.get("fps")
        if isinstance(fps, bool) or not isinstance(fps, int | float) or fps <= 0:
            raise EpisodeError(path, "fps", f"expected a positive number, got {fps!r}")
        self.fps = float(fps)
        features = info.get("features")
        if not isinstance(features, dict):
            raise EpisodeError(
                path, "features", f"expected a mapping, got {type(features).__name__}"
            )
        self.features = features
        self.state_dim = self._vector(STATE)
        self.action_dim = self._vector(ACTION)
        self.optional = {}  # field -> key, present with the state's shape
        for field, key in OPTIONAL.items():
            if key in features and self._vector(key) == self.state_dim:
                self.optional[field] = key
        self.joint_names = _names(features[STATE], self.state_dim)
        images = [
            k for k, f in features.items() if isinstance(f, dict) and f.get("dtype") == "image"
        ]
        if images:
            raise EpisodeError(
                path,
                f"features.{images[0]}",
                "dtype 'image' (frames stored inside the parquet files) is not supported; "
                "expected dtype 'video' (mp4 files)",
            )
        self.video_keys = [
            k for k, f in features.items() if isinstance(f, dict) and f.get("dtype") == "video"
        ]
        if not self.video_keys:
            raise EpisodeError(
                path,
                "features",
                "no camera (expected features of dtype 'video', e.g. observation.images.<camera>)",
            )
        self.cameras = {k: camera_name(k) for k in self.video_keys}
        names = list(self.cameras.values())
        for key, cam in self.cameras.items():
            if names.count(cam) > 1 or "/" in cam or "." in cam or not cam:
                raise EpisodeError(
                    path, f"features.{key}", f"camera name {cam!r} is not unique or not usable"
                )
        self.shapes = {k: self._frame_shape(k) for k in self.video_keys}
        templates = {}
        for name, fields in (
            ("data_path", ("chunk_index", "file_index")),
            ("video_path", ("video_key", "chunk_index", "file_index")),
        ):
            value = info.get(name)
            if not isinstance(value, str) or any("{" + f not in value for f in fields):
                raise EpisodeError(
                    path,
                    name,
                    f"expected a path template with {', '.join('{' + f + '}' for f in fields)}, "
                    f"got {value!r}",
                )
            templates[name] = value
        self.data_path, self.video_path = templates["data_path"], templates["video_path"]
        self.total_episodes = info.get("total_episodes")

    def _vector(self, key: str) -> int:
        f = self.features.get(key)
        where = f"features.{key}"
        if not isinstance(f, dict):
            raise EpisodeError(self.path, where, "missing (required: dtype float32, shape [D])")
        shape = f.get("shape")
        if f.get("dtype") not in ("float32", "float64"):
            raise EpisodeError(
                self.path, f"{where}.dtype", f"expected float32 or float64, got {f.get('dtype')!r}"
            )
        if not (isinstance(shape, list) and len(shape) == 1 and int(shape[0]) > 0):
            raise EpisodeError(self.path, f"{where}.shape", f"expected [D] with D > 0, got {shape}")
        return int(shape[0])

    def _frame_shape(self, key: str) -> tuple[int, int]:
        f = self.features[key]
        shape, names = f.get("shape"), f.get("names")
        ok = isinstance(shape, list) and len(shape) == 3 and all(isinstance(s, int) for s in shape)
        if ok and names in (["channels", "height", "width"], ("channels", "height", "width")):
            shape = [shape[1], shape[2], shape[0]]
        if not ok or shape[2] != 3 or min(shape) < 1:
            raise EpisodeError(
                self.path, f"features.{key}.shape", f"expected [height, width, 3], got {shape}"
            )
        return int(shape[0]), int(shape[1])


def _episode_rows(info: _Info) -> list[dict[str, Any]]:
    """Every row of meta/episodes/*, sorted by episode_index, with the columns needed."""
    folder = info.root / "meta" / "episodes"
    files = sorted(folder.glob(EPISODES_GLOB))
    if not files:
        raise EpisodeError(folder, "file", f"no episode tables (expected {EPISODES_GLOB})")
    need = ["episode_index", "length", "data/chunk_index", "data/file_index"]
    for key in info.video_keys:
        need += [f"videos/{key}/{c}" for c in ("chunk_index", "file_index")]
        need += [f"videos/{key}/{c}" for c in ("from_timestamp", "to_timestamp")]
    rows: list[dict[str, Any]] = []
    for path in files:
        try:
            names = pq.read_schema(path).names
        except (OSError, pa.ArrowException) as err:
            raise EpisodeError(path, "file", f"not a readable parquet file: {err}") from None
        missing = [c for c in need if c not in names]
        if missing:
            raise EpisodeError(path, missing[0], "missing column (LeRobot v3 episodes table)")
        cols = need + (["tasks"] if "tasks" in names else [])
        for row in pq.read_table(path, columns=cols).to_pylist():
            rows.append({**row, "_table": path})
    rows.sort(key=lambda r: r["episode_index"])
    for prev, row in itertools.pairwise(rows):
        if row["episode_index"] == prev["episode_index"]:
            raise EpisodeError(
                row["_table"], "episode_index", f"episode {row['episode_index']} listed twice"
            )
    for row in rows:
        if not isinstance(row["length"], int) or row["length"] < 1:
            raise EpisodeError(
                row["_table"],
                "length",
                f"expected a positive frame count for episode {row['episode_index']}, "
                f"got {row['length']!r}",
            )
    if info.total_episodes is not None and info.total_episodes != len(rows):
        raise EpisodeError(
            info.path,
            "total_episodes",
            f"expected {len(rows)} (the rows of meta/episodes), got {info.total_episodes!r}",
        )
    return rows


def _matrix(table: pa.Table, column: str, dim: int, shown: Path) -> np.ndarray:
    """A list column of `dim` numbers per row -> (N, dim) float."""
    arr = table.column(column).combine_chunks()
    if not (
        pa.types.is_list(arr.type)
        or pa.types.is_large_list(arr.type)
        or pa.types.is_fixed_size_list(arr.type)
    ):
        raise EpisodeError(
            shown, column, f"expected a list of {dim} numbers per row, got {arr.type}"
        )
    if arr.null_count:
        raise EpisodeError(shown, column, f"expected no null rows, found {arr.null_count}")
    lengths = pc.list_value_length(arr).to_numpy(zero_copy_only=False)
    bad = np.flatnonzero(lengths != dim)
    if len(bad):
        raise EpisodeError(
            shown,
            column,
            f"expected {dim} values per row (features.{column}.shape), got {lengths[bad[0]]} "
            f"at row {bad[0]}",
        )
    values = arr.flatten().to_numpy(zero_copy_only=False)
    if values.dtype.kind != "f":
        raise EpisodeError(shown, column, f"expected float values, got {values.dtype}")
    return values.reshape(len(arr), dim)


class _Dataset:
    """One dataset folder: checked metadata, every episode's rows, decoders while copying."""

    def __init__(self, root: Path, progress: bool) -> None:
        self.root = root
        self.info = info = _Info(root)
        rows = _episode_rows(info)
        self.lowdim: dict[int, dict[str, np.ndarray]] = {}
        self.frame_ranges: dict[tuple[int, str], tuple[Path, int]] = {}  # (episode, key) -> first
        self._cursors: dict[str, VideoCursor] = {}
        self._file_sha: dict[Path, str] = {}
        by_file: dict[tuple[int, int], list[dict[str, Any]]] = {}
        for row in rows:
            by_file.setdefault((row["data/chunk_index"], row["data/file_index"]), []).append(row)
        for (chunk, file), eps in tqdm(
            by_file.items(), desc=f"validate {root.name}", disable=not progress
        ):
            self._read_data(root / info.data_path.format(chunk_index=chunk, file_index=file), eps)
        self.episodes: list[StoreEpisode] = []
        videos: dict[Path, list[tuple[str, int, int, int]]] = {}  # file -> (key, ep, first, stop)
        for row in rows:
            e = row["episode_index"]
            n = row["length"]
            ts = self.lowdim[e].pop("_timestamp")
            for key in info.video_keys:
                field = f"videos/{key}"
                vpath = root / info.video_path.format(
                    video_key=key,
                    chunk_index=row[f"{field}/chunk_index"],
                    file_index=row[f"{field}/file_index"],
                )
                t0, t1 = row[f"{field}/from_timestamp"], row[f"{field}/to_timestamp"]
                if not vpath.is_file():
                    raise EpisodeError(vpath, field, f"missing (video of episode {e})")
                span = (t1 - t0) * info.fps
                if abs(span - n) > 0.5:
                    raise EpisodeError(
                        row["_table"],
                        f"{field}/to_timestamp",
                        f"episode {e} spans {t1 - t0:g} s of video ({span:.2f} frames at "
                        f"{info.fps:g} fps), expected its length {n}",
                    )
                frames = np.rint((t0 + ts) * info.fps).astype(np.int64)  # (n,)
                first = int(frames[0])
                if first < 0 or (np.diff(frames) != 1).any():
                    raise EpisodeError(
                        row["_table"],
                        f"{field}/from_timestamp",
                        f"episode {e}: expected consecutive video frames from {t0:g} s, got "
                        f"frame numbers {frames[:4].tolist()}...",
                    )
                self.frame_ranges[(e, key)] = (vpath, first)
                videos.setdefault(vpath, []).append((key, e, first, first + n))
        for vpath, uses in videos.items():
            self._check_video(vpath, uses)
        for row in rows:
            self.episodes.append(self._episode(row))

    def _read_data(self, path: Path, eps: list[dict[str, Any]]) -> None:
        info = self.info
        if not path.is_file():
            raise EpisodeError(
                path, "file", f"missing (data of episodes {[r['episode_index'] for r in eps]})"
            )
        try:
            names = pq.read_schema(path).names
        except (OSError, pa.ArrowException) as err:
            raise EpisodeError(path, "file", f"not a readable parquet file: {err}") from None
        cols = [STATE, ACTION, *info.optional.values(), *FRAME_COLUMNS]
        missing = [c for c in cols if c not in names]
        if missing:
            raise EpisodeError(path, missing[0], "missing column (LeRobot v3 data file)")
        table = pq.read_table(path, columns=cols)
        mats = {"qpos": _matrix(table, STATE, info.state_dim, path)}
        mats["action"] = _matrix(table, ACTION, info.action_dim, path)
        for field, key in info.optional.items():
            mats[field] = _matrix(table, key, info.state_dim, path)
        col = {c: table.column(c).to_numpy() for c in FRAME_COLUMNS}
        for row in eps:
            e, n = row["episode_index"], row["length"]
            idx = np.flatnonzero(col["episode_index"] == e)
            if len(idx) != n:
                raise EpisodeError(
                    path,
                    "episode_index",
                    f"expected {n} rows of episode {e} (its length in "
                    f"{row['_table'].relative_to(self.root)}), "
                    f"got {len(idx)}",
                )
            idx = idx[np.argsort(col["frame_index"][idx], kind="stable")]
            frame_index = col["frame_index"][idx]
            if (frame_index != np.arange(n)).any():
                raise EpisodeError(
                    path, "frame_index", f"episode {e}: expected 0..{n - 1}, got gaps or repeats"
                )
            ts = col["timestamp"][idx].astype(np.float64)
            step = np.diff(ts)
            if len(step) and np.abs(step - 1.0 / info.fps).max() > TIMESTAMP_TOL_S:
                i = int(np.argmax(np.abs(step - 1.0 / info.fps)))
                raise EpisodeError(
                    path,
                    "timestamp",
                    f"episode {e}: expected steps of 1/fps = {1.0 / info.fps:g} s, got "
                    f"{step[i]:g} s after frame {i}",
                )
            ep = {name: np.ascontiguousarray(m[idx]) for name, m in mats.items()}
            for name, arr in ep.items():
                key = {"qpos": STATE, "action": ACTION, **info.optional}[name]
                _check_numeric(f"{path} (episode {e})", key, arr, n)
            self.lowdim[e] = {**ep, "_timestamp": ts}

    def _check_video(self, path: Path, uses: list[tuple[str, int, int, int]]) -> None:
        key = uses[0][0]
        field = f"videos/{key}"
        meta = probe_video(path, field)
        h, w = self.info.shapes[key]
        if tuple(meta.get("size", ())) != (w, h):
            got = meta.get("size")
            raise EpisodeError(
                path, field, f"expected frames of {h}x{w} (features.{key}.shape), got {got}"
            )
        fps = float(meta.get("fps") or 0)
        if abs(fps - self.info.fps) > 1e-3:
            raise EpisodeError(
                path, field, f"expected {self.info.fps:g} fps (info.json), got {fps:g}"
            )
        duration = meta.get("duration")
        stop = max(u[3] for u in uses)
        if isinstance(duration, int | float) and duration * fps < stop - 1:
            e = max(uses, key=lambda u: u[3])[1]
            raise EpisodeError(
                path,
                field,
                f"video shorter than its episodes: {duration:g} s ({duration * fps:.0f} frames), "
                f"episode {e} needs frames up to {stop - 1}",
            )
        self._file_sha[path] = sha256(path)

    def _episode(self, row: dict[str, Any]) -> StoreEpisode:
        info, e, n = self.info, row["episode_index"], row["length"]
        low = self.lowdim[e]
        h = hashlib.sha256()  # the episode's content: its rows and the videos holding its frames
        for name in sorted(low):
            h.update(name.encode() + low[name].astype(np.float32).tobytes())
        for key in info.video_keys:
            vpath, first = self.frame_ranges[(e, key)]
            h.update(f"{key}:{self._file_sha[vpath]}:{first}:{n}".encode())
        cameras = tuple(info.cameras[k] for k in info.video_keys)
        ep_info = EpisodeInfo(
            path=f"{self.root} (episode {e})",
            length=n,
            state_dim=info.state_dim,
            action_dim=info.action_dim,
            cameras=cameras,
            image_shapes={info.cameras[k]: info.shapes[k] for k in info.video_keys},
            fps=info.fps,
            fields=("qpos", *(f for f in ("qvel", "effort") if f in info.optional)),
            joint_names=info.joint_names,
        )
        source = {
            "name": f"{self.root.name}/episode_{e:06d}",
            "sha256": h.hexdigest(),
            "frames": n,
            "seed": None,
            "success": None,
            "relaxed_success": None,
            "tasks": list(row.get("tasks") or []),
        }
        key_of = {cam: key for key, cam in info.cameras.items()}
        return StoreEpisode(
            ep_info,
            source,
            lowdim=lambda e=e: self.lowdim[e],
            frames=lambda cam, block, e=e, n=n: self._frames(key_of[cam], e, n, block),
        )

    def _frames(self, key: str, e: int, n: int, block: int) -> Iterator[np.ndarray]:
        vpath, first = self.frame_ranges[(e, key)]
        cursor = self._cursors.get(key)
        if cursor is None or cursor.path != vpath:
            if cursor is not None:
                cursor.close()
            cursor = self._cursors[key] = VideoCursor(vpath, f"videos/{key}", self.info.shapes[key])
        for s in range(0, n, block):
            yield cursor.read(first + s, first + min(s + block, n), f"episode {e}")

    def close(self) -> None:
        for cursor in self._cursors.values():
            cursor.close()
        self._cursors = {}


@contextlib.contextmanager
def lerobot_episodes(
    sources: Iterable[str | os.PathLike], progress: bool = True
) -> Iterator[list[StoreEpisode]]:
    """The episodes of one or more LeRobot v3 dataset folders, checked, in episode order; the
    video decoders they open are closed on exit."""
    datasets: list[_Dataset] = []
    try:
        for src in sources:
            root = Path(src)
            if not is_lerobot_dataset(root):
                raise EpisodeError(
                    root / "meta" / "info.json", "file", "missing (not a LeRobot dataset folder)"
                )
            datasets.append(_Dataset(root, progress))
        yield [ep for ds in datasets for ep in ds.episodes]
    finally:
        for ds in datasets:
            ds.close()


__all__ = ["camera_name", "lerobot_episodes"]
