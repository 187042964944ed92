"""Zarr v3 helpers shared by the store and the pair cache: codecs, sharded image arrays, checks.

Images are chunked one frame per chunk (a random read decodes one frame) inside shards of about
`SHARD_BYTES` uncompressed, so a store of thousands of frames is a few dozen files (fast for DVC to
hash; REFERENCE.md). Frames are written in shard-aligned blocks, so each shard is written once and
the bytes on disk depend only on the data (re-ingest gives identical files).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import zarr
from zarr.codecs import BloscCodec

SHARD_BYTES = 64 * 2**20
LOWDIM_CHUNK_ROWS = 1 << 16


def compressor(frames: bool = False) -> BloscCodec:
    """Blosc zstd level 3 (fast to decode at random-read time).

    Frames without shuffling: on rendered 96x128 frames that is ~35x smaller than raw and decodes
    at ~12k frames/s, against ~8x and ~7k frames/s with bitshuffle. Float arrays byte-shuffled.
    """
    return BloscCodec(cname="zstd", clevel=3, shuffle="noshuffle" if frames else "shuffle")


class StoreFormatError(ValueError):
    """A path is not a complete store of the expected format (missing, partial or foreign)."""


def shard_frames(frame_shape: tuple[int, ...], n_frames: int) -> int:
    """Frames per shard: about SHARD_BYTES uncompressed, at least 1, at most the array length."""
    frame_bytes = int(np.prod(frame_shape))
    return int(max(1, min(max(n_frames, 1), SHARD_BYTES // max(frame_bytes, 1))))


def create_frames(group: zarr.Group, name: str, n: int, frame_shape: tuple[int, ...]) -> zarr.Array:
    """An (n, *frame_shape) uint8 array chunked one frame per chunk, sharded."""
    s = shard_frames(frame_shape, n)
    return group.create_array(
        name,
        shape=(n, *frame_shape),
        dtype="uint8",
        chunks=(1, *frame_shape),
        shards=(s, *frame_shape),
        compressors=compressor(frames=True),
        fill_value=0,
    )


def write_lowdim(group: zarr.Group, name: str, data: np.ndarray) -> zarr.Array:
    """A small array (per-frame vectors, indices) written in one go with row chunks."""
    data = np.ascontiguousarray(data)
    rows = max(1, min(len(data), LOWDIM_CHUNK_ROWS))
    arr = group.create_array(
        name,
        shape=data.shape,
        dtype=data.dtype,
        chunks=(rows, *data.shape[1:]),
        compressors=compressor(),
        fill_value=0 if data.dtype != bool else False,
    )
    arr[...] = data
    return arr


class FrameWriter:
    """Append frames to a sharded array, flushing whole shards (each shard written exactly once)."""

    def __init__(self, arr: zarr.Array) -> None:
        self.arr = arr
        self.shard = arr.shards[0] if arr.shards else arr.chunks[0]
        self.pos = 0  # frames flushed
        self.buf: list[np.ndarray] = []
        self.buffered = 0

    def append(self, frames: np.ndarray) -> None:
        self.buf.append(frames)
        self.buffered += len(frames)
        if self.buffered >= self.shard:
            block = np.concatenate(self.buf)  # (buffered, H, W, 3)
            n_full = (len(block) // self.shard) * self.shard
            self.arr[self.pos : self.pos + n_full] = block[:n_full]
            self.pos += n_full
            rest = block[n_full:]
            self.buf, self.buffered = ([rest] if len(rest) else []), len(rest)

    def close(self) -> None:
        if self.buffered:
            block = np.concatenate(self.buf)
            self.arr[self.pos : self.pos + len(block)] = block
            self.pos += len(block)
            self.buf, self.buffered = [], 0
        if self.pos != self.arr.shape[0]:
            raise RuntimeError(
                f"{self.arr.path}: wrote {self.pos} frames, expected {self.arr.shape[0]}"
            )


def open_checked(path: str | os.PathLike, fmt: str, version: int, stage: str) -> zarr.Group:
    """Open a finished store or cache; anything else (missing, half-written, foreign) is refused.

    The format attributes are the last thing a writer sets, and outputs appear under their name
    only once complete, so a killed run's leftovers never pass this check.
    """
    path = Path(path)
    if not path.exists():
        raise StoreFormatError(f"{path}: not found (run `corract data {stage}` to create it)")
    try:
        group = zarr.open_group(str(path), mode="r", zarr_format=3)
    except (FileNotFoundError, ValueError, KeyError, TypeError) as err:
        raise StoreFormatError(
            f"{path}: not a Zarr v3 group ({err}); rerun `corract data {stage}`"
        ) from None
    attrs: dict[str, Any] = dict(group.attrs)
    if attrs.get("format") != fmt:
        raise StoreFormatError(
            f"{path}: attrs.format: expected {fmt!r}, got {attrs.get('format')!r} "
            f"(incomplete or foreign; rerun `corract data {stage}`)"
        )
    if attrs.get("format_version") != version:
        raise StoreFormatError(
            f"{path}: attrs.format_version: expected {version}, got {attrs.get('format_version')!r}"
        )
    return group
