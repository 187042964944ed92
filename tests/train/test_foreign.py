"""'Bring your own episodes' through training: a real robot's recordings (ALOHA-like: cameras
`cam_high`, `cam_left_wrist`, `cam_right_wrist`, 14-dim state and action, 50 Hz, no simulator
attributes) go through ingest -> pairs -> a few optimizer steps of every policy, and the saved
policy file loads and predicts 14-dim actions for those cameras."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from corract.config import Params
from corract.policies.registry import registered_policies
from corract.train import FitResult, fit

CAMERAS = ("cam_high", "cam_left_wrist", "cam_right_wrist")
DIM, FPS = 14, 50.0
JOINTS = [f"{side}_{j}" for side in ("left", "right") for j in range(7)]


def write_foreign_episodes(folder: Path, lengths: tuple[int, ...], hw=(60, 80)) -> list[Path]:
    """ACT-layout files as a real robot's recorder leaves them: qpos/action/images only, no fps
    (given to ingest), no camera_names (taken from the image datasets), no simulator attrs."""
    from corract.data.episode import episode_name, write_episode
    from corract.data.synthetic import synthetic_episode

    rng = np.random.default_rng(7)
    paths = []
    for i, n in enumerate(lengths):
        ep = synthetic_episode(rng, n, cameras=CAMERAS, height=hw[0], width=hw[1], dim=DIM)
        path = write_episode(
            folder / episode_name(i),
            qpos=ep["qpos"],
            action=ep["action"],
            images=ep["images"],
            fps=FPS,
            joint_names=JOINTS,
        )
        with h5py.File(path, "r+") as f:
            for key in ("fps", "sim", "camera_names"):
                del f.attrs[key]
        paths.append(path)
    return paths


@pytest.fixture(scope="module")
def foreign(tmp_path_factory, smoke_params: Params) -> tuple[Params, Path]:
    from corract.data.ingest import ingest, open_store
    from corract.data.pairs import build_pairs

    root = tmp_path_factory.mktemp("foreign")
    write_foreign_episodes(root / "episodes", (12, 10, 14))
    store = ingest([root / "episodes"], root / "episodes.zarr", fps=FPS, progress=False)
    attrs = dict(open_store(store).attrs)
    assert attrs["cameras"] == sorted(CAMERAS) and attrs["state_dim"] == DIM
    assert attrs["joint_names"] == JOINTS and attrs["fps"] == FPS and attrs["sim"] is None
    data = dataclasses.replace(smoke_params.data, correlation_camera="cam_high")
    # eval_every_epochs on: fit must skip the closed loop (the bench has none of these cameras)
    train = dataclasses.replace(smoke_params.train, eval_every_epochs=1)
    params = dataclasses.replace(smoke_params, data=data, train=train)
    return params, build_pairs(store, root / "pairs.zarr", params.data, progress=False)


@pytest.fixture(scope="module")
def runs(foreign, tmp_path_factory) -> dict[str, FitResult]:
    params, pairs = foreign
    out = tmp_path_factory.mktemp("models")
    return {
        # one whole epoch (3 optimizer steps): its end would run the closed loop if not skipped
        name: fit(params, name, pairs, out / f"{name}.ckpt", progress=False)
        for name in registered_policies()
    }


@pytest.mark.parametrize("name", registered_policies())
def test_foreign_store_trains_and_its_policy_predicts_14_dims(runs, foreign, name) -> None:
    from corract.evaluate import bench_mismatch
    from corract.policies import load_policy
    from corract.policies.summary import dummy_observation

    params, _ = foreign
    result = runs[name]
    m = result.metrics
    assert m["epochs"] == 1 and m["steps"] == 3 and np.isfinite(m["train_loss"])
    assert "eval_success" not in m  # no closed loop on the simulator
    policy = load_policy(result.checkpoint)
    f = policy.features  # recorded in the policy file
    assert f.cameras == tuple(sorted(CAMERAS)) and f.correlation_camera == "cam_high"
    assert (f.state_dim, f.action_dim, f.fps) == (DIM, DIM, FPS)
    assert (f.image_height, f.image_width) == (params.data.image_height, params.data.image_width)
    obs = dummy_observation(f, policy.prev_cameras, batch=2)
    torch.manual_seed(0)
    chunk = policy.predict_action_chunk(obs)
    assert chunk.shape[0] == 2 and chunk.shape[2] == DIM and torch.isfinite(chunk).all()
    policy.reset()
    assert policy.select_action(obs).shape == (2, DIM)
    # evaluation on the simulator refuses it, saying why: its rate, then its cameras
    assert "trained at 50 Hz" in bench_mismatch(f, params.sim)
    at_50 = dataclasses.replace(params.sim, control_hz=int(FPS), physics_hz=250)
    assert "the bench has no camera(s) ['cam_high'" in bench_mismatch(f, at_50)


def test_cache_built_for_other_cameras_is_refused(foreign) -> None:
    params, pairs = foreign
    other = dataclasses.replace(
        params, data=dataclasses.replace(params.data, correlation_camera="cam_left_wrist")
    )
    with pytest.raises(ValueError, match=r"attrs.correlation_camera: built for 'cam_high'"):
        fit(other, "act", pairs, max_steps=1, progress=False)
    picked = dataclasses.replace(
        params, data=dataclasses.replace(params.data, cameras=("cam_high",))
    )
    with pytest.raises(ValueError, match=r"attrs.cameras: built with .*rebuild it"):
        fit(picked, "act", pairs, max_steps=1, progress=False)
