"""Episodes -> Zarr store: contents, determinism, atomicity under kill -9."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import zarr

from corract.config import DataConfig
from corract.data import read_episode
from corract.data.ingest import STORE_FORMAT, ingest, open_store
from corract.data.pairs import build_pairs
from corract.data.zarr_io import StoreFormatError
from sim.config import CAMERA_NAMES, JOINT_NAMES


def test_store_round_trip(episodes: list[Path], tmp_path: Path, lengths: tuple[int, ...]) -> None:
    store = open_store(ingest([episodes[0].parent], tmp_path / "s.zarr", progress=False))
    ends = store["meta/episode_ends"][:]
    assert ends.dtype == np.int64 and ends.tolist() == np.cumsum(lengths).tolist()
    starts = [0, *ends[:-1]]
    for path, s, e in zip(episodes, starts, ends, strict=True):
        ep = read_episode(path)
        for name in ("qpos", "qvel", "effort", "action"):
            arr = store[f"data/{name}"]
            assert arr.dtype == np.float32
            np.testing.assert_array_equal(arr[s:e], getattr(ep, name))
        for cam in CAMERA_NAMES:
            np.testing.assert_array_equal(store[f"data/images/{cam}"][s:e], ep.images[cam])
    img = store["data/images/hand_eye"]
    assert img.chunks == (1, 32, 40, 3) and img.shards is not None
    attrs = dict(store.attrs)
    assert attrs["format"] == STORE_FORMAT and attrs["fps"] == 10.0
    assert attrs["cameras"] == list(CAMERA_NAMES) and attrs["joint_names"] == list(JOINT_NAMES)
    assert attrs["state_dim"] == 7 and attrs["n_frames"] == sum(lengths)
    assert [s["name"] for s in attrs["sources"]] == [p.name for p in episodes]
    assert all(len(s["sha256"]) == 64 for s in attrs["sources"])
    assert attrs["scenarios"][0]["name"] == "synthetic"


def test_reingest_gives_identical_files(episodes: list[Path], tmp_path: Path, all_files) -> None:
    a = ingest([episodes[0].parent], tmp_path / "a.zarr", progress=False)
    b = ingest(list(episodes), tmp_path / "b.zarr", progress=False)  # same files, named one by one
    first = all_files(a)
    assert first == all_files(b)
    ingest([episodes[0].parent], a, progress=False)  # overwrite in place
    assert all_files(a) == first
    # only the shards, not one file per frame (DVC hashing)
    assert len(first) < 40


KILLER = """
import os, signal, sys
import corract.data.ingest as ing
calls = []
original = ing._hdf5_frames
def copy_then_die(*args):
    calls.append(1)
    if len(calls) == 3:
        os.kill(os.getpid(), signal.SIGKILL)
    return original(*args)
ing._hdf5_frames = copy_then_die
ing.ingest([sys.argv[1]], sys.argv[2], progress=False)
"""


def test_killed_ingest_leaves_nothing_a_later_stage_accepts(
    episodes: list[Path], tmp_path: Path
) -> None:
    out = tmp_path / "s.zarr"
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(KILLER), str(episodes[0].parent), str(out)],
        capture_output=True,
        env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])},
    )
    assert proc.returncode == -9, proc.stderr.decode()
    assert not out.exists()
    leftovers = [p for p in tmp_path.iterdir() if p.name.startswith(".s.zarr.tmp-")]
    assert len(leftovers) == 1  # the half-written temporary ...
    with pytest.raises(StoreFormatError, match=r"attrs\.format"):
        open_store(leftovers[0])  # ... is refused even when opened by its own name
    with pytest.raises(StoreFormatError, match="not found"):
        build_pairs(out, tmp_path / "p.zarr", DataConfig(), progress=False)
    ingest([episodes[0].parent], out, progress=False)  # rerunning completes and cleans up
    assert open_store(out).attrs["n_episodes"] == len(episodes)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episodes", "s.zarr"]


def test_foreign_folder_is_not_a_store(tmp_path: Path) -> None:
    zarr.open_group(str(tmp_path / "x.zarr"), mode="w", zarr_format=3).attrs["format"] = "other"
    with pytest.raises(StoreFormatError, match=r"expected 'corract\.episodes'"):
        open_store(tmp_path / "x.zarr")
