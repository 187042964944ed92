"""LeRobotDataset v3 as an input: a small dataset written here in the documented layout (parquet
data and episode tables, several episodes back to back in each mp4, two data files, a camera split
over two video files) ingests into the same store as the HDF5 path, and its problems are errors
naming the file and the field."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from corract.config import DataConfig
from corract.data.episode import EpisodeError, episode_name, write_episode
from corract.data.ingest import ingest, open_store
from corract.data.pairs import build_pairs, open_pairs
from corract.data.synthetic import synthetic_episode

FPS, DIM, HW = 50, 14, (24, 32)
KEYS = ("observation.images.cam_high", "observation.images.cam_left_wrist")
CAMERAS = ("cam_high", "cam_left_wrist")
LENGTHS = (10, 7, 12)
JOINTS = [f"{side}_{j}" for side in ("left", "right") for j in range(7)]
DATA = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
# where each episode lives: data file, and per camera the video file (episodes back to back)
DATA_FILE = (0, 0, 1)
VIDEO_FILE = {KEYS[0]: (0, 0, 0), KEYS[1]: (0, 0, 1)}
LOSSLESS = ("libx264rgb", "rgb24", ["-qp", "0"])  # exact frames, so the test compares exactly
AV1 = ("libsvtav1", "yuv420p", ["-crf", "30", "-preset", "10"])  # LeRobot's default codec


def make_episodes(seed: int = 0) -> list[dict]:
    rng = np.random.default_rng(seed)
    return [
        synthetic_episode(rng, n, cameras=CAMERAS, height=HW[0], width=HW[1], dim=DIM)
        for n in LENGTHS
    ]


def write_mp4(path: Path, frames: np.ndarray, codec=LOSSLESS) -> None:
    import imageio_ffmpeg

    name, pix_fmt, params = codec
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = imageio_ffmpeg.write_frames(
        str(path),
        (frames.shape[2], frames.shape[1]),
        fps=FPS,
        codec=name,
        pix_fmt_in="rgb24",
        pix_fmt_out=pix_fmt,
        macro_block_size=1,
        quality=None,
        output_params=params,
        ffmpeg_log_level="error",
    )
    writer.send(None)
    for frame in frames:
        writer.send(np.ascontiguousarray(frame))
    writer.close()


def _vectors(x: np.ndarray, fixed: bool) -> pa.Array:
    flat = pa.array(x.reshape(-1), pa.float32())
    if fixed:
        return pa.FixedSizeListArray.from_arrays(flat, x.shape[1])
    return pa.ListArray.from_arrays(
        pa.array(np.arange(0, x.size + 1, x.shape[1]), pa.int32()), flat
    )


def write_lerobot(root: Path, episodes: list[dict], codec=LOSSLESS) -> Path:
    """A LeRobotDataset v3.0 folder of `episodes` (synthetic_episode dicts)."""
    features = {
        "observation.state": {"dtype": "float32", "shape": [DIM], "names": JOINTS},
        "action": {"dtype": "float32", "shape": [DIM], "names": JOINTS},
        **{
            key: {
                "dtype": "video",
                "shape": [*HW, 3],
                "names": ["height", "width", "channels"],
                "info": {"video.fps": FPS, "video.codec": codec[0], "video.pix_fmt": codec[1]},
            }
            for key in KEYS
        },
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    }
    info = {
        "codebase_version": "v3.0",
        "robot_type": "aloha",
        "total_episodes": len(episodes),
        "total_frames": sum(LENGTHS),
        "total_tasks": 1,
        "chunks_size": 1000,
        "fps": FPS,
        "splits": {"train": f"0:{len(episodes)}"},
        "data_path": DATA,
        "video_path": VIDEO,
        "features": features,
    }
    (root / "meta").mkdir(parents=True)
    (root / "meta" / "info.json").write_text(json.dumps(info, indent=2))
    (root / "meta" / "stats.json").write_text("{}")
    pq.write_table(
        pa.table({"task_index": [0], "task": ["pick up the cube"]}), root / "meta" / "tasks.parquet"
    )
    starts = np.concatenate([[0], np.cumsum(LENGTHS)[:-1]])
    rows: dict[str, list] = {"episode_index": [], "tasks": [], "length": []}
    rows.update({"data/chunk_index": [], "data/file_index": []})
    rows.update({"dataset_from_index": [], "dataset_to_index": []})
    for f in range(max(DATA_FILE) + 1):  # several episodes per data file
        eps = [e for e in range(len(episodes)) if DATA_FILE[e] == f]
        cat = lambda name, eps=eps: np.concatenate([episodes[e][name] for e in eps])
        frame_index = np.concatenate([np.arange(LENGTHS[e]) for e in eps])
        table = pa.table(
            {
                "observation.state": _vectors(cat("qpos"), fixed=f == 1),
                "action": _vectors(cat("action"), fixed=f == 1),
                "timestamp": pa.array(frame_index / FPS, pa.float32()),
                "frame_index": frame_index,
                "episode_index": np.concatenate([np.full(LENGTHS[e], e) for e in eps]),
                "index": np.concatenate([starts[e] + np.arange(LENGTHS[e]) for e in eps]),
                "task_index": np.zeros(len(frame_index), np.int64),
            }
        )
        path = root / DATA.format(chunk_index=0, file_index=f)
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, path)
    for e in range(len(episodes)):
        rows["episode_index"].append(e)
        rows["tasks"].append(["pick up the cube"])
        rows["length"].append(LENGTHS[e])
        rows["data/chunk_index"].append(0)
        rows["data/file_index"].append(DATA_FILE[e])
        rows["dataset_from_index"].append(int(starts[e]))
        rows["dataset_to_index"].append(int(starts[e] + LENGTHS[e]))
    for key, cam in zip(KEYS, CAMERAS, strict=True):
        files = VIDEO_FILE[key]
        for c in ("chunk_index", "file_index", "from_timestamp", "to_timestamp"):
            rows[f"videos/{key}/{c}"] = []
        for f in range(max(files) + 1):  # episodes back to back in one mp4
            eps = [e for e in range(len(episodes)) if files[e] == f]
            t = 0.0
            for e in eps:
                rows[f"videos/{key}/chunk_index"].append(0)
                rows[f"videos/{key}/file_index"].append(f)
                rows[f"videos/{key}/from_timestamp"].append(t)
                t += LENGTHS[e] / FPS
                rows[f"videos/{key}/to_timestamp"].append(t)
            frames = np.concatenate([episodes[e]["images"][cam] for e in eps])
            write_mp4(
                root / VIDEO.format(video_key=key, chunk_index=0, file_index=f), frames, codec
            )
    rows["stats/action/mean"] = [np.zeros(DIM).tolist()] * len(episodes)  # ignored
    path = root / "meta" / "episodes" / "chunk-000" / "file-000.parquet"
    path.parent.mkdir(parents=True)
    pq.write_table(pa.table(rows), path)
    return root


@pytest.fixture
def episodes() -> list[dict]:
    return make_episodes()


@pytest.fixture
def dataset(tmp_path: Path, episodes: list[dict]) -> Path:
    return write_lerobot(tmp_path / "aloha_v3", episodes)


def test_lerobot_v3_ingests_into_the_hdf5_paths_store(
    dataset: Path, episodes: list[dict], tmp_path: Path
) -> None:
    store = open_store(ingest([dataset], tmp_path / "lr.zarr", progress=False))  # auto-detected
    attrs = dict(store.attrs)
    assert attrs["source_format"] == "lerobot" and attrs["cameras"] == list(CAMERAS)
    assert (attrs["state_dim"], attrs["action_dim"], attrs["fps"]) == (DIM, DIM, FPS)
    assert attrs["joint_names"] == JOINTS and attrs["episode_lengths"] == list(LENGTHS)
    assert attrs["image_shapes"] == {c: list(HW) for c in CAMERAS}
    assert attrs["sources"][2]["name"] == "aloha_v3/episode_000002"
    assert attrs["sources"][2]["tasks"] == ["pick up the cube"]
    np.testing.assert_array_equal(
        store["data/qpos"][:], np.concatenate([e["qpos"] for e in episodes])
    )
    for cam in CAMERAS:  # lossless video: every frame back exactly, episodes at their offsets
        want = np.concatenate([e["images"][cam] for e in episodes])
        np.testing.assert_array_equal(store[f"data/images/{cam}"][:], want)

    # The same episodes as HDF5 files: the same arrays and the same attribute schema.
    for i, e in enumerate(episodes):
        write_episode(
            tmp_path / "h5" / episode_name(i),
            qpos=e["qpos"],
            action=e["action"],
            images=e["images"],
            fps=FPS,
            joint_names=JOINTS,
        )
    h5 = open_store(ingest([tmp_path / "h5"], tmp_path / "h5.zarr", progress=False))
    assert sorted(h5.attrs) == sorted(attrs)
    arrays = lambda g: (
        sorted(k for k, _ in g["data"].arrays()) + sorted(k for k, _ in g["data/images"].arrays())
    )
    assert arrays(h5) == arrays(store)
    for name in ("qpos", "action", *(f"images/{c}" for c in CAMERAS)):
        np.testing.assert_array_equal(h5[f"data/{name}"][:], store[f"data/{name}"][:])
    np.testing.assert_array_equal(h5["meta/episode_ends"][:], store["meta/episode_ends"][:])

    # ... and the pairs stage takes it as it is
    cfg = DataConfig(correlation_camera="cam_high", image_height=16, image_width=16, chunk_size=4)
    pairs = open_pairs(build_pairs(tmp_path / "lr.zarr", tmp_path / "p.zarr", cfg, progress=False))
    assert pairs.attrs["cameras"] == list(CAMERAS) and pairs.attrs["state_dim"] == DIM


def test_cli_ingest_format_lerobot(dataset: Path, tmp_path: Path) -> None:
    from pipeline.cli import app

    out = tmp_path / "s.zarr"
    args = ["data", "ingest", str(dataset), "--out", str(out), "--format", "lerobot"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert open_store(out).attrs["n_episodes"] == len(LENGTHS)
    res = CliRunner().invoke(
        app, ["data", "ingest", str(dataset), "--out", str(out), "--format", "hdf5"]
    )
    assert res.exit_code != 0 and "no *.hdf5 episode files" in str(res.exception)


def test_av1_video_decodes_within_lossy_tolerance(tmp_path: Path, episodes: list[dict]) -> None:
    """LeRobot's default codec (AV1, yuv420p): lossy, so frames agree only approximately."""
    try:
        root = write_lerobot(tmp_path / "av1", episodes, codec=AV1)
    except (OSError, RuntimeError) as err:  # an ffmpeg without libsvtav1
        pytest.skip(f"cannot encode AV1 here: {err}")
    store = open_store(ingest([root], tmp_path / "s.zarr", progress=False))
    for cam in CAMERAS:
        got = store[f"data/images/{cam}"][:].astype(np.float64)
        want = np.concatenate([e["images"][cam] for e in episodes])
        assert got.shape == want.shape
        err, shifted = np.abs(got - want).mean(), np.abs(got[1:] - want[:-1]).mean()
        assert err < 6.0 and err < 0.75 * shifted, (cam, err, shifted)  # not off by a frame


def _edit_info(root: Path, edit) -> None:
    path = root / "meta" / "info.json"
    info = json.loads(path.read_text())
    edit(info)
    path.write_text(json.dumps(info))


def _rewrite_parquet(path: Path, edit) -> None:
    pq.write_table(edit(pq.read_table(path)), path)


def _short_video(root: Path) -> Path:
    path = root / VIDEO.format(video_key=KEYS[1], chunk_index=0, file_index=0)
    eps = make_episodes()
    write_mp4(
        path, np.concatenate([eps[0]["images"][CAMERAS[1]], eps[1]["images"][CAMERAS[1]][:-3]])
    )
    return path


BREAKS = {
    "v2": (
        lambda root: _edit_info(root, lambda info: info.update(codebase_version="v2.1")),
        r"meta/info\.json: codebase_version: expected v3\.x \(LeRobotDataset v3\), got 'v2\.1' "
        r"\(convert it",
    ),
    "no state": (
        lambda root: _edit_info(root, lambda info: info["features"].pop("observation.state")),
        r"meta/info\.json: features\.observation\.state: missing",
    ),
    "missing column": (
        lambda root: _rewrite_parquet(
            root / DATA.format(chunk_index=0, file_index=1), lambda t: t.drop_columns(["action"])
        ),
        r"file-001\.parquet: action: missing column",
    ),
    "row dropped": (
        lambda root: _rewrite_parquet(
            root / DATA.format(chunk_index=0, file_index=0), lambda t: t.slice(0, t.num_rows - 1)
        ),
        r"data/chunk-000/file-000\.parquet: episode_index: expected 7 rows of episode 1 \(its "
        r"length in meta/episodes/chunk-000/file-000\.parquet\), got 6",
    ),
    "video missing": (
        lambda root: (root / VIDEO.format(video_key=KEYS[0], chunk_index=0, file_index=0)).unlink(),
        r"cam_high/chunk-000/file-000\.mp4: videos/observation\.images\.cam_high: missing",
    ),
    "video short": (
        _short_video,
        r"cam_left_wrist/chunk-000/file-000\.mp4: videos/observation\.images\.cam_left_wrist: "
        r"video shorter than its episodes",
    ),
}


@pytest.mark.parametrize("case", sorted(BREAKS))
def test_broken_dataset_names_file_field_and_expectation(
    dataset: Path, tmp_path: Path, case: str
) -> None:
    breaker, message = BREAKS[case]
    breaker(dataset)
    out = tmp_path / "s.zarr"
    with pytest.raises(EpisodeError, match=message):
        ingest([dataset], out, progress=False)
    assert not out.exists()


def test_video_ending_early_is_caught_while_decoding(
    dataset: Path, tmp_path: Path, monkeypatch
) -> None:
    """A container whose header claims enough frames but holds fewer: the decode-time check."""
    import corract.data.lerobot as lr

    path = _short_video(dataset)
    probe = lr.probe_video
    monkeypatch.setattr(lr, "probe_video", lambda p, f: {**probe(p, f), "duration": None})
    out = tmp_path / "s.zarr"
    with pytest.raises(
        EpisodeError, match=r"it ends after 14 frames, episode 1 needs frames 10..16"
    ):
        ingest([dataset], out, progress=False)
    assert not out.exists()
    with pytest.raises(EpisodeError) as err:
        ingest([dataset], out, progress=False)
    assert err.value.path == str(path) and err.value.field == f"videos/{KEYS[1]}"


def test_mixed_sources_are_refused(dataset: Path, tmp_path: Path) -> None:
    other = tmp_path / "h5"
    other.mkdir()
    with pytest.raises(EpisodeError, match=r"h5: format: not a LeRobot dataset"):
        ingest([dataset, other], tmp_path / "s.zarr", progress=False)
