"""Each bad input gives an EpisodeError naming the file and the field, and no store is written."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest

from corract.data import EpisodeError, read_episode, validate_episode, write_episode
from corract.data.ingest import ingest
from corract.data.synthetic import synthetic_episode


def _replace(path: Path, key: str, data: np.ndarray) -> None:
    with h5py.File(path, "r+") as f:
        del f[key]
        f.create_dataset(key, data=data)


def truncated(eps: list[Path]) -> Path:
    raw = eps[1].read_bytes()
    eps[1].write_bytes(raw[: len(raw) // 2])
    return eps[1]


def unequal_lengths(eps: list[Path]) -> Path:
    with h5py.File(eps[2], "r") as f:
        action = f["action"][()]
    _replace(eps[2], "action", action[:-3])
    return eps[2]


def nan_value(eps: list[Path]) -> Path:
    with h5py.File(eps[0], "r") as f:
        qvel = f["observations/qvel"][()]
    qvel[4, 2] = np.nan
    _replace(eps[0], "observations/qvel", qvel)
    return eps[0]


def missing_camera(eps: list[Path]) -> Path:
    with h5py.File(eps[3], "r+") as f:
        del f["observations/images/hand_eye"]
    return eps[3]


def wrong_dtype(eps: list[Path]) -> Path:
    with h5py.File(eps[1], "r") as f:
        img = f["observations/images/global_side"][()]
    _replace(eps[1], "observations/images/global_side", img.astype(np.float32))
    return eps[1]


def empty_episode(eps: list[Path]) -> Path:
    with h5py.File(eps[2], "r+") as f:
        for key in list(f["observations"]):
            if key != "images":
                shape = f[f"observations/{key}"].shape
                del f[f"observations/{key}"]
                f.create_dataset(f"observations/{key}", shape=(0, shape[1]), dtype="f4")
        for cam in list(f["observations/images"]):
            shape = f[f"observations/images/{cam}"].shape
            del f[f"observations/images/{cam}"]
            f.create_dataset(f"observations/images/{cam}", shape=(0, *shape[1:]), dtype="u1")
        del f["action"]
        f.create_dataset("action", shape=(0, 7), dtype="f4")
    return eps[2]


def image_size_differs(eps: list[Path]) -> Path:
    with h5py.File(eps[3], "r") as f:
        img = f["observations/images/global_front"][()]
    _replace(eps[3], "observations/images/global_front", img[:, :-4])  # 28 rows instead of 32
    return eps[3]


CASES: dict[str, tuple[Callable[[list[Path]], Path], str, str]] = {
    # name: (corruption, field named in the message, words of the expectation)
    "truncated": (truncated, "file", "truncated"),
    "unequal_lengths": (unequal_lengths, "/action", "expected 15 time steps"),
    "nan": (nan_value, "/observations/qvel", "expected finite values"),
    "missing_camera": (missing_camera, "/observations/images/hand_eye", "missing"),
    "wrong_dtype": (wrong_dtype, "/observations/images/global_side", "expected dtype uint8"),
    "empty": (empty_episode, "/observations/qpos", "at least one time step"),
    "image_size": (image_size_differs, "/observations/images/global_front", "32x40"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input_names_file_and_field_and_writes_nothing(
    case: str, episodes: list[Path], tmp_path: Path
) -> None:
    corrupt, field, words = CASES[case]
    bad = corrupt(episodes)
    out = tmp_path / "store.zarr"
    with pytest.raises(EpisodeError) as err:
        ingest([episodes[0].parent], out, progress=False)
    msg = str(err.value)
    assert err.value.path == str(bad) and err.value.field == field
    assert msg.startswith(f"{bad}: {field}: ") and words in msg, msg
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["episodes"]  # no temporary left behind


def test_round_trip_of_one_episode(tmp_path: Path) -> None:
    ep = synthetic_episode(np.random.default_rng(0), 6, cameras=("a", "b"), height=16, width=24)
    path = write_episode(tmp_path / "e.hdf5", seed=5, **ep)
    back = read_episode(path)
    np.testing.assert_array_equal(back.qpos, ep["qpos"])
    np.testing.assert_array_equal(back.effort, ep["effort"])
    np.testing.assert_array_equal(back.images["b"], ep["images"]["b"])
    info = back.info
    assert (info.length, info.cameras, info.image_shapes["a"]) == (6, ("a", "b"), (16, 24))
    assert (info.fps, info.seed, info.success, info.scenario) == (10.0, 5, True, ep["scenario"])
    with h5py.File(path) as f:
        assert f["observations/images/a"].chunks == (1, 16, 24, 3)  # ACT's per-frame chunks
        assert f["observations/images/a"].compression == "gzip"


def test_writer_refuses_bad_arrays(tmp_path: Path) -> None:
    ep = synthetic_episode(np.random.default_rng(0), 6, cameras=("a",), height=16, width=24)
    ep["action"] = ep["action"][:5]
    with pytest.raises(EpisodeError, match="/action: expected 6 time steps"):
        write_episode(tmp_path / "e.hdf5", **ep)
    assert list(tmp_path.iterdir()) == []


def test_foreign_file_without_optional_fields(tmp_path: Path) -> None:
    """A real robot's ACT file: no fps, no qvel/effort, no camera_names; fps comes from --fps."""
    path = tmp_path / "episode_0.hdf5"
    rng = np.random.default_rng(1)
    with h5py.File(path, "w") as f:
        f.attrs["sim"] = False
        f.create_dataset("observations/qpos", data=rng.normal(size=(5, 14)).astype("f4"))
        f.create_dataset("observations/images/cam_high", data=np.zeros((5, 16, 16, 3), "u1"))
        f.create_dataset("action", data=rng.normal(size=(5, 14)).astype("f4"))
    info = validate_episode(path)
    assert info.fields == ("qpos",) and info.fps is None and info.cameras == ("cam_high",)
    with pytest.raises(EpisodeError, match=r"attrs\.fps: missing"):
        ingest([path], tmp_path / "s.zarr", progress=False)
    ingest([path], tmp_path / "s.zarr", fps=50, progress=False)
    import zarr

    root = zarr.open_group(str(tmp_path / "s.zarr"), mode="r")
    assert root.attrs["fps"] == 50 and root.attrs["joint_names"][0] == "q0"
    assert sorted(root["data"].array_keys()) == ["action", "qpos"]
