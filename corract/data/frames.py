"""Fast random reads of single frames from the sharded image arrays the pipeline writes.

Going through the zarr API costs about 1.5-2 ms per frame here (metadata, shard-index reads,
event-loop round trips); a training batch needs dozens of frames. `ShardFrameReader` reads the
Zarr v3 sharding layout directly (spec: zarr-specs v3 `sharding_indexed`, index at the end as
(offset, nbytes) uint64 pairs + crc32c): each shard's index is read once per process, then a frame
is one `pread` and one blosc decode. It accepts only the exact codec chain `zarr_io.create_frames`
writes; anything else uses `ZarrFrameReader` (the zarr async API, frames fetched concurrently).
Both return identical arrays (tested).
"""

from __future__ import annotations

import asyncio
import json
import os
from pathlib import Path
from typing import Any

import numcodecs.blosc
import numpy as np

_MISSING = np.uint64(2**64 - 1)  # index entry of a chunk never written (it equals fill_value)


class UnsupportedLayout(ValueError):
    """The array's metadata is not the layout ShardFrameReader understands."""


def _check_layout(meta: dict[str, Any]) -> tuple[tuple[int, ...], int]:
    """(frame shape, frames per shard) of a supported array, else UnsupportedLayout."""
    try:
        (codec,) = meta["codecs"]
        cfg = codec["configuration"]
        inner = [c["name"] for c in cfg["codecs"]]
        index = [c["name"] for c in cfg["index_codecs"]]
        ok = (
            codec["name"] == "sharding_indexed"
            and meta["data_type"] == "uint8"
            and meta["chunk_key_encoding"]
            == {"name": "default", "configuration": {"separator": "/"}}
            and inner == ["bytes", "blosc"]
            and index == ["bytes", "crc32c"]
            and cfg["index_codecs"][0].get("configuration", {}).get("endian", "little") == "little"
            and cfg.get("index_location", "end") == "end"
            and cfg["chunk_shape"][0] == 1
            and list(cfg["chunk_shape"][1:]) == list(meta["shape"][1:])
        )
    except (KeyError, TypeError, ValueError) as err:
        raise UnsupportedLayout(f"unexpected metadata: {err}") from None
    if not ok:
        raise UnsupportedLayout("codec chain differs from zarr_io.create_frames")
    shard = meta["chunk_grid"]["configuration"]["chunk_shape"][0]
    return tuple(meta["shape"][1:]), int(shard)


class ShardFrameReader:
    """Frames of one sharded (N, H, W, 3) uint8 array by direct shard reads."""

    def __init__(self, array_dir: str | os.PathLike) -> None:
        self.dir = Path(array_dir)
        meta = json.loads((self.dir / "zarr.json").read_text())
        self.frame_shape, self.shard = _check_layout(meta)
        self.n = int(meta["shape"][0])
        self.fill = np.full(self.frame_shape, meta.get("fill_value", 0), dtype=np.uint8)
        self._pid = -1
        self._fds: dict[int, int] = {}
        self._index: dict[int, np.ndarray] = {}

    def _open(self, s: int) -> tuple[int, np.ndarray]:
        if self._pid != os.getpid():  # a forked worker opens its own descriptors
            self._pid, self._fds, self._index = os.getpid(), {}, {}
        if s not in self._fds:
            path = self.dir / "c" / str(s) / "/".join("0" * len(self.frame_shape))
            try:
                fd = os.open(path, os.O_RDONLY)
            except FileNotFoundError:  # zarr writes no shard whose frames all equal fill_value
                self._fds[s], self._index[s] = -1, np.full((self.shard, 2), _MISSING)
                return self._fds[s], self._index[s]
            nbytes = self.shard * 16 + 4  # (offset, nbytes) uint64 per chunk + crc32c
            raw = os.pread(fd, nbytes, os.fstat(fd).st_size - nbytes)
            index = np.frombuffer(raw[:-4], dtype="<u8")  # drop the crc32c
            self._index[s] = index.reshape(self.shard, 2)  # (chunks per shard, (offset, nbytes))
            self._fds[s] = fd
        return self._fds[s], self._index[s]

    def close(self) -> None:
        if getattr(self, "_pid", -1) == os.getpid():  # only this process's descriptors
            for fd in self._fds.values():
                if fd >= 0:
                    os.close(fd)
        self._fds, self._index = {}, {}

    def __del__(self) -> None:
        self.close()

    def frame(self, i: int) -> np.ndarray:
        if not 0 <= i < self.n:
            raise IndexError(f"{self.dir}: frame {i} out of range [0, {self.n})")
        fd, index = self._open(i // self.shard)
        offset, nbytes = index[i % self.shard]
        if offset == _MISSING:
            return self.fill.copy()
        raw = numcodecs.blosc.decompress(os.pread(fd, int(nbytes), int(offset)))
        return np.frombuffer(raw, dtype=np.uint8).reshape(self.frame_shape)  # (H, W, 3)

    def read(self, index: np.ndarray) -> np.ndarray:
        """Frames `index` (B,) -> (B, H, W, 3)."""
        out = np.empty((len(index), *self.frame_shape), dtype=np.uint8)
        for b, i in enumerate(index):
            out[b] = self.frame(int(i))
        return out

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_pid": -1, "_fds": {}, "_index": {}}


class ZarrFrameReader:
    """Frames through the zarr async API, all frames of one call fetched concurrently."""

    def __init__(self, array_dir: str | os.PathLike) -> None:
        self.dir = Path(array_dir)
        self._pid, self._loop, self._arr = -1, None, None

    def _ensure(self) -> None:
        if self._pid != os.getpid():
            import zarr.api.asynchronous as za

            self._pid, self._loop = os.getpid(), asyncio.new_event_loop()
            self._arr = self._loop.run_until_complete(za.open_array(store=str(self.dir), mode="r"))

    def read(self, index: np.ndarray) -> np.ndarray:
        self._ensure()

        async def gather() -> list[np.ndarray]:
            return await asyncio.gather(*(self._arr.getitem(int(i)) for i in index))

        frames = self._loop.run_until_complete(gather())
        return np.stack(frames) if frames else np.zeros((0, *self._arr.shape[1:]), np.uint8)

    def __getstate__(self) -> dict[str, Any]:
        return {"dir": self.dir, "_pid": -1, "_loop": None, "_arr": None}


def frame_reader(array_dir: str | os.PathLike) -> ShardFrameReader | ZarrFrameReader:
    """The fast reader when the layout is ours, else the zarr-API reader."""
    try:
        return ShardFrameReader(array_dir)
    except UnsupportedLayout:
        return ZarrFrameReader(array_dir)
