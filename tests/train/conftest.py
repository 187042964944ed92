"""Fixtures: a tiny synthetic frame-pair cache built with the data package's own functions
(write_episode -> ingest -> build_pairs) and a temporary MLflow SQLite store."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from corract.compose import compose_params
from corract.config import Params
from sim.config import CAMERA_NAMES, JOINT_NAMES

EPISODES, FRAMES = 4, 10


def synthetic_pairs(root: Path, params: Params, episodes: int = EPISODES, frames: int = FRAMES):
    """Episodes of a bright square drifting across every camera while the joints follow it.

    Images are written at the profile's sim resolution and resized by `build_pairs` to the
    training resolution, as in the real pipeline.
    """
    from corract.data.episode import episode_name, write_episode
    from corract.data.ingest import ingest
    from corract.data.pairs import build_pairs

    h, w = params.sim.image_height, params.sim.image_width
    rng = np.random.default_rng(0)
    ep_dir = root / "episodes"
    for e in range(episodes):
        start = rng.uniform(0.2, 0.6, size=2)
        velocity = rng.uniform(-0.02, 0.02, size=2)
        t = np.arange(frames)[:, None]
        pos = start + velocity * t  # (T, 2) square centre in [0, 1]
        qpos = np.concatenate([np.repeat(pos, 3, axis=1), t / frames], axis=1)  # (T, 7)
        action = np.roll(qpos, -1, axis=0)
        action[-1] = qpos[-1]
        images = {}
        for cam in CAMERA_NAMES:
            img = rng.integers(0, 40, size=(frames, h, w, 3), dtype=np.uint8)
            for i, (y, x) in enumerate(pos):
                cy, cx = int(y * h), int(x * w)
                img[i, max(cy - 4, 0) : cy + 4, max(cx - 4, 0) : cx + 4] = 255
            images[cam] = img
        write_episode(
            ep_dir / episode_name(e),
            qpos=qpos.astype(np.float32),
            action=action.astype(np.float32),
            images=images,
            fps=float(params.sim.control_hz),
            seed=e,
            success=True,
            joint_names=JOINT_NAMES,
        )
    store = ingest([ep_dir], root / "episodes.zarr", progress=False)
    return build_pairs(store, root / "pairs.zarr", params.data, progress=False)


@pytest.fixture(autouse=True)
def _restore_torch_flags():
    """Trainers built directly in these tests set torch's global determinism flags."""
    from corract.train import torch_flags_restored

    with torch_flags_restored():
        yield


@pytest.fixture(scope="session")
def smoke_params() -> Params:
    return compose_params("smoke")


@pytest.fixture(scope="session")
def pairs_path(tmp_path_factory: pytest.TempPathFactory, smoke_params: Params) -> Path:
    return synthetic_pairs(tmp_path_factory.mktemp("cache"), smoke_params)


@pytest.fixture(scope="session")
def mlflow_uri(tmp_path_factory: pytest.TempPathFactory) -> str:
    """A temporary SQLite tracking store, its schema created once for the session."""
    from pipeline import tracking

    uri = f"sqlite:///{tmp_path_factory.mktemp('mlflow') / 'mlflow.db'}"
    tracking.ensure_experiment(uri)
    return uri
