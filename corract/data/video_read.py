"""Reading frames of video files in order, for the LeRobot reader (corract/data/lerobot.py).

Decoding is ffmpeg's (imageio-ffmpeg's binary: AV1, h264, hevc, ...), frames counted from 0 at
the file's own rate, none duplicated or dropped (`-fps_mode passthrough`). Every failure is an
`EpisodeError` that names the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from corract.data.episode import EpisodeError


class VideoCursor:
    """Sequential frames of one video file; a request behind the current position reopens it."""

    def __init__(self, path: Path, field: str, hw: tuple[int, int]) -> None:
        self.path, self.field, self.hw = path, field, hw
        self._gen: Any = None
        self.pos = 0

    def _open(self) -> None:
        import imageio_ffmpeg

        self.close()
        # passthrough: every decoded frame once, none duplicated or dropped to fit a rate
        self._gen = imageio_ffmpeg.read_frames(
            str(self.path), pix_fmt="rgb24", output_params=["-fps_mode", "passthrough"]
        )
        try:
            next(self._gen)  # the metadata
        except (OSError, RuntimeError, StopIteration) as err:
            raise EpisodeError(self.path, self.field, f"cannot decode the video: {err}") from None
        self.pos = 0

    def read(self, start: int, stop: int, what: str) -> np.ndarray:
        """Frames [start, stop) -> (stop - start, H, W, 3) uint8."""
        if self._gen is None or start < self.pos:
            self._open()
        h, w = self.hw
        out = np.empty((stop - start, h, w, 3), dtype=np.uint8)
        while self.pos < stop:
            try:
                raw = next(self._gen)
            except StopIteration:
                raise EpisodeError(
                    self.path,
                    self.field,
                    f"video shorter than its episodes: it ends after {self.pos} frames, {what} "
                    f"needs frames {start}..{stop - 1}",
                ) from None
            except (OSError, RuntimeError) as err:
                raise EpisodeError(
                    self.path, self.field, f"cannot decode frame {self.pos}: {err}"
                ) from None
            if self.pos >= start:
                out[self.pos - start] = np.frombuffer(raw, np.uint8).reshape(h, w, 3)
            self.pos += 1
        return out

    def close(self) -> None:
        if self._gen is not None:
            self._gen.close()  # stops ffmpeg
            self._gen = None


def probe_video(path: Path, field: str) -> dict[str, Any]:
    """The first item imageio-ffmpeg yields for a file: its metadata (size, fps, duration)."""
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path), pix_fmt="rgb24")
    try:
        return next(gen)
    except (OSError, RuntimeError, StopIteration) as err:
        raise EpisodeError(path, field, f"not a readable video: {err}") from None
    finally:
        gen.close()
