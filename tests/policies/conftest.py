"""Shared helpers: features of a profile and random raw batches in the data contract's layout."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from corract.compose import compose_params
from corract.policies import PolicyFeatures


def _features_for(profile: str) -> PolicyFeatures:
    p = compose_params(profile)
    return PolicyFeatures(
        cameras=p.sim.cameras,
        image_height=p.data.image_height,
        image_width=p.data.image_width,
        state_dim=7,
        action_dim=7,
        chunk_size=p.data.chunk_size,
        correlation_camera=p.data.correlation_camera,
        fps=float(p.sim.control_hz),
    )


def _smooth_actions(b: int, k: int, d: int, g: torch.Generator) -> torch.Tensor:
    """Joint-target-like chunks: a random offset plus a slow sinusoid per joint, (b, k, d)."""
    t = torch.arange(k, dtype=torch.float32)[None, :, None]  # (1, k, 1)
    offset, phase = torch.randn(b, 1, d, generator=g), torch.rand(b, 1, d, generator=g) * 6.28
    return offset + 0.5 * torch.sin(0.3 * t + phase)


def _make_batch(
    f: PolicyFeatures, b: int, seed: int = 0, prev_cameras: tuple[str, ...] | None = None
) -> dict:
    """A raw batch with every key of the data contract (`corract/data/dataset.py`): uint8
    images, qpos, actions (the last two steps padded), efforts (7: J1..J6 and the finger), the
    grip clock and the hold label (the chunk's last three steps at rest), so that a profile's
    policy with state_effort, a grip clock or a hold head finds what it reads."""
    g = torch.Generator().manual_seed(seed)
    shape = (b, 3, f.image_height, f.image_width)
    img = lambda: torch.randint(0, 256, shape, generator=g, dtype=torch.uint8)
    pad = torch.zeros(b, f.chunk_size, dtype=torch.bool)
    pad[:, -2:] = True
    return {
        "qpos": torch.randn(b, f.state_dim, generator=g),
        "prev_qpos": torch.randn(b, f.state_dim, generator=g),
        "images": {c: img() for c in f.cameras},
        "prev_images": {c: img() for c in (f.cameras if prev_cameras is None else prev_cameras)},
        "action": _smooth_actions(b, f.chunk_size, f.action_dim, g),
        "action_is_pad": pad,
        "effort": torch.randn(b, 7, generator=g),
        "grip_seconds": torch.rand(b, generator=g) * 5.0,
        "hold": (torch.arange(f.chunk_size) >= f.chunk_size - 3).float().expand(b, -1).clone(),
    }


def _closed_loop_batches(policy, gap: int, frames: list[dict]) -> list[dict]:
    """Step `frames` (observations without images: qpos, ...; every camera sees a black frame)
    through the closed loop's PolicySource and return the batch the policy got at each step."""
    from corract.rollout import PolicySource

    f = policy.features
    black = np.zeros((f.image_height, f.image_width, 3), np.uint8)
    frames = [dict(obs, images=dict.fromkeys(f.cameras, black)) for obs in frames]
    seen: list[dict] = []
    inner = policy.predict_action_chunk
    policy.predict_action_chunk = lambda batch: seen.append(batch) or inner(batch)
    src = PolicySource(policy, gap)
    src.reset(frames[0], 0)
    for obs in frames:
        src.observe(obs)
        src.predict(obs)
    return seen


@pytest.fixture(scope="session")
def closed_loop_batches():
    """closed_loop_batches(policy, gap, frames) -> the batch the policy saw at each step."""
    return _closed_loop_batches


@pytest.fixture(autouse=True)
def _one_thread():
    """One intra-op thread: on the shared 2-core machine, 2 threads under load are many times
    slower (OpenMP spin-waits), and these tiny models gain nothing from a second thread."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def features_for():
    """features_for(profile) -> PolicyFeatures of that profile (7 joints)."""
    return _features_for


@pytest.fixture(scope="session")
def make_batch():
    """make_batch(features, b, seed=0, prev_cameras=None) -> raw batch dict."""
    return _make_batch


@pytest.fixture(scope="session")
def smoke_features() -> PolicyFeatures:
    return _features_for("smoke")
