"""Shared fixtures of the sim tests: smoke-size envs (48x64 images) keep the suite fast."""

from __future__ import annotations

import pytest

import sim

SMOKE = {"image_height": 48, "image_width": 64}


@pytest.fixture
def smoke_env():
    """Factory: smoke_env(name="standard", seed=0, **overrides); every env is closed afterwards."""
    made = []

    def make(name: str = "standard", seed: int | None = 0, **overrides):
        env = sim.make_env(name, seed=seed, **{**SMOKE, **overrides})
        made.append(env)
        return env

    yield make
    for env in made:
        env.close()


@pytest.fixture
def env(smoke_env):
    return smoke_env()
