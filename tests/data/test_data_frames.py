"""The direct shard reader returns exactly what zarr returns; unknown layouts fall back."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
import zarr

import corract.data.zarr_io as zio
from corract.data.frames import ShardFrameReader, ZarrFrameReader, frame_reader


@pytest.fixture
def frames_array(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[Path, np.ndarray]:
    monkeypatch.setattr(zio, "SHARD_BYTES", 5 * 8 * 10 * 3)  # 5 frames per shard
    rng = np.random.default_rng(0)
    data = rng.integers(0, 255, (23, 8, 10, 3), dtype=np.uint8)  # last shard partial
    data[7] = 0  # equals fill_value: zarr writes no chunk for it
    data[10:15] = 0  # a whole shard of fill: zarr writes no shard file
    root = zarr.open_group(str(tmp_path / "x.zarr"), mode="w", zarr_format=3)
    writer = zio.FrameWriter(zio.create_frames(root, "images/cam", len(data), (8, 10, 3)))
    writer.append(data[:9])
    writer.append(data[9:])
    writer.close()
    return tmp_path / "x.zarr" / "images" / "cam", data


def test_shard_reader_matches_zarr(frames_array: tuple[Path, np.ndarray]) -> None:
    path, data = frames_array
    reader = frame_reader(path)
    assert isinstance(reader, ShardFrameReader) and reader.shard == 5
    index = np.array([0, 7, 22, 12, 4, 5, 22, 3])
    np.testing.assert_array_equal(reader.read(index), data[index])
    np.testing.assert_array_equal(ZarrFrameReader(path).read(index), data[index])
    np.testing.assert_array_equal(reader.read(np.arange(23)), zarr.open_array(str(path))[:])
    with pytest.raises(IndexError):
        reader.frame(23)
    clone = pickle.loads(pickle.dumps(reader))  # what a spawned loader worker receives
    np.testing.assert_array_equal(clone.read(index), data[index])


def test_other_layouts_use_zarr(tmp_path: Path) -> None:
    arr = zarr.create_array(
        str(tmp_path / "y.zarr"), shape=(4, 8, 8, 3), chunks=(2, 8, 8, 3), dtype="u1"
    )
    arr[:] = 9
    reader = frame_reader(tmp_path / "y.zarr")
    assert isinstance(reader, ZarrFrameReader)
    assert (reader.read(np.array([3, 0])) == 9).all()
