"""Grid cells: the drawn cell is reported (info, spec, rollout rows) and drawn from its own stream.

A grid scenario without a fixed cell draws one per episode from the episode seed's cell stream
([seed, 2]), so the start's own draws ([seed, 0]) are those of `standard` with the same seed.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

import sim
from pipeline.cli import app
from sim.rollout import run_episode, summarize

GRIDS = ["monte_carlo", "grayscale"]
SEEDS = range(6)


class HoldAgent:
    """Holds the initial targets, gripper open: a cheap agent for rollout rows."""

    def reset(self, obs: dict, info: dict, seed: int | None = None) -> None:
        self.a = np.asarray(obs["qpos"], dtype=np.float32)

    def act(self, obs: dict, info: dict) -> np.ndarray:
        return self.a


@pytest.mark.parametrize("name", GRIDS)
def test_a_drawn_cell_is_reported_in_info_and_spec(name, smoke_env):
    env = smoke_env(name).unwrapped
    cells = env.scenario.cells()
    assert "cell" not in env.scenario_spec()  # nothing drawn yet, nothing fixed
    seen = set()
    for seed in SEEDS:
        _, info = env.reset(seed=seed)
        cell = info["cell"]
        assert isinstance(cell, int) and 0 <= cell < len(cells)
        spec = env.scenario_spec()
        assert spec["cell"] == cell and spec["cell_values"] == cells[cell] and spec["cell_drawn"]
        json.dumps(spec)
        _, _, _, _, step_info = env.step(env.action_space.sample())
        assert step_info["cell"] == cell
        seen.add(cell)
    assert len(seen) > 1  # drawn per episode, not once
    assert env.cell is None  # the fixed cell stays unset


@pytest.mark.parametrize("name", GRIDS)
def test_a_fixed_cell_is_kept_and_none_draws_again(name, smoke_env):
    fixed = smoke_env(name, cell=3).unwrapped
    assert fixed.scenario_spec()["cell"] == 3 and not fixed.scenario_spec()["cell_drawn"]
    assert [fixed.reset(seed=s)[1]["cell"] for s in SEEDS] == [3] * len(SEEDS)
    _, info = fixed.reset(seed=0, options={"cell": 5})
    assert info["cell"] == 5 and fixed.cell == 5
    assert fixed.reset(seed=1)[1]["cell"] == 5  # a reset option fixes the cell from then on
    drawn = smoke_env(name).unwrapped
    fixed.reset(seed=0, options={"cell": None})  # back to drawing
    assert fixed.cell is None
    for s in SEEDS:
        assert fixed.reset(seed=s)[1]["cell"] == drawn.reset(seed=s)[1]["cell"]


def test_non_grid_scenarios_report_no_cell(smoke_env):
    env = smoke_env("standard").unwrapped
    _, info = env.reset(seed=0)
    assert info["cell"] is None and "cell" not in env.scenario_spec()


def test_monte_carlo_pairs_with_standard(smoke_env):
    """Same seed, same target start (pose and velocity): the drawn cell only moves the arm."""
    mc, std = smoke_env("monte_carlo").unwrapped, smoke_env("standard").unwrapped
    cells = mc.scenario.cells()
    moved = 0
    for seed in SEEDS:
        _, a = mc.reset(seed=seed)
        _, b = std.reset(seed=seed)
        np.testing.assert_array_equal(a["target_pose"], b["target_pose"])
        np.testing.assert_array_equal(a["target_velocity"], b["target_velocity"])
        c = cells[a["cell"]]
        dq = mc._targets[0][:2] - std._targets[0][:2]
        np.testing.assert_allclose(dq, [c["dq1"], c["dq2"]], atol=1e-12)
        moved += bool(np.any(dq))
    assert moved  # some drawn cell is not the centre one


def test_grayscale_sets_offset_and_speed_but_pairs_the_yaw(smoke_env):
    gray, std = smoke_env("grayscale").unwrapped, smoke_env("standard").unwrapped
    cells = gray.scenario.cells()
    for seed in SEEDS:
        _, a = gray.reset(seed=seed)
        _, b = std.reset(seed=seed)
        c = cells[a["cell"]]
        assert a["target_pose"][3] == b["target_pose"][3]  # the yaw pairs
        assert a["target_pose"][1] == pytest.approx(c["lateral_offset"])
        assert a["target_speed"] == pytest.approx(c["speed"], rel=1e-9)


@pytest.mark.parametrize("name", GRIDS)
def test_drawn_cells_are_deterministic(name, smoke_env):
    e1, e2 = smoke_env(name, seed=4), smoke_env(name, seed=4)
    i1 = [e1.reset()[1] for _ in range(4)]
    i2 = [e2.reset()[1] for _ in range(4)]
    assert [i["cell"] for i in i1] == [i["cell"] for i in i2]
    for a, b in zip(i1, i2, strict=True):
        np.testing.assert_array_equal(a["target_pose"], b["target_pose"])
        assert a["episode_seed"] == b["episode_seed"]


def test_a_fixed_cell_gives_the_drawn_episode(smoke_env):
    """Fixing the cell a seed would draw changes nothing else: the episode is the same."""
    drawn = smoke_env("monte_carlo").unwrapped
    _, a = drawn.reset(seed=2)
    fixed = smoke_env("monte_carlo", cell=a["cell"]).unwrapped
    _, b = fixed.reset(seed=2)
    np.testing.assert_array_equal(a["target_pose"], b["target_pose"])
    np.testing.assert_array_equal(drawn._targets[0], fixed._targets[0])


def test_rollout_rows_carry_the_cell(smoke_env):
    env = smoke_env("monte_carlo", control_hz=20)
    results = [run_episode(env, HoldAgent(), seed=s, max_steps=2) for s in (0, 1, 2)]
    expected = [smoke_env("monte_carlo").reset(seed=s)[1]["cell"] for s in (0, 1, 2)]
    out = summarize(results)
    assert [r["cell"] for r in out["per_episode"]] == expected
    assert all(r["control_hz"] == 20.0 for r in out["per_episode"]) and out["control_hz"] == 20.0


@pytest.mark.parametrize("cell", [None, 7])
def test_cli_rows_report_the_cell(cell):
    args = ["sim", "rollout", "--scenario", "grayscale", "--episodes", "2", "--seed", "0"]
    args += ["--json", "--profile", "smoke"]
    if cell is not None:
        args += ["--cell", str(cell)]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    assert out["cell"] == cell and out["control_hz"] > 0
    cells = [r["cell"] for r in out["per_episode"]]
    if cell is None:
        env = sim.make_env("grayscale", seed=0, image_height=48, image_width=64)
        assert cells == [env.reset(seed=s)[1]["cell"] for s in (0, 1)]
        env.close()
    else:
        assert cells == [cell, cell]
