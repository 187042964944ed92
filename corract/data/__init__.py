"""Demonstrations: episode files (ACT HDF5) -> Zarr store -> frame-pair cache -> torch datasets.

Import the torch side from `corract.data.dataset` (kept out of here so the CLI's data commands
don't pay for torch and lightning).
"""

from corract.data.episode import (
    Episode,
    EpisodeError,
    EpisodeInfo,
    episode_name,
    read_episode,
    validate_episode,
    write_episode,
)
from corract.data.pairs import load_stats

__all__ = [
    "Episode",
    "EpisodeError",
    "EpisodeInfo",
    "episode_name",
    "load_stats",
    "read_episode",
    "validate_episode",
    "write_episode",
]
