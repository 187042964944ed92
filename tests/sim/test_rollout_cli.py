"""`corract sim rollout`: JSON keys, the mp4 of the three views, clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
from typer.testing import CliRunner

from corract.compose import compose_params
from pipeline.cli import app
from sim.config import CAMERA_NAMES
from sim.rollout import side_by_side, write_video

runner = CliRunner()
JOINTS = ["j1", "j2", "j3", "j4", "j5", "j6"]


@pytest.fixture(scope="module")
def rollout_with_video(tmp_path_factory) -> tuple[dict, Path]:
    """One smoke-profile expert episode with --json and --video (run once for the module)."""
    video = tmp_path_factory.mktemp("video") / "rollout.mp4"
    args = ["sim", "rollout", "--policy", "expert", "--scenario", "standard", "--episodes", "1"]
    args += ["--seed", "0", "--json", "--profile", "smoke", "--video", str(video)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout), video


def test_json_has_the_documented_keys(rollout_with_video) -> None:
    out, _ = rollout_with_video
    for key in (
        "success_rate",
        "relaxed_success_rate",
        "masd",
        "rms_jerk",
        "episodes",
        "steps_per_second",
    ):
        assert key in out, key
    assert out["episodes"] == 1
    assert 0.0 <= out["success_rate"] <= out["relaxed_success_rate"] <= 1.0
    assert sorted(out["masd"]) == JOINTS and sorted(out["rms_jerk"]) == JOINTS
    assert all(np.isfinite(v) and v >= 0 for v in out["masd"].values())
    assert out["steps_per_second"] > 0
    (row,) = out["per_episode"]
    assert row["seed"] == 0 and row["steps"] > 0
    assert row["masd"] == out["masd"]  # one episode: the mean is that episode


def test_video_is_a_readable_mp4_of_the_three_views(rollout_with_video) -> None:
    out, video = rollout_with_video
    cfg = compose_params("smoke").sim
    frames = np.stack(list(iio.imiter(video)))  # (T, H, 3W, 3)
    steps = out["per_episode"][0]["steps"]
    assert frames.shape == (steps + 1, cfg.image_height, len(CAMERA_NAMES) * cfg.image_width, 3)
    assert frames.dtype == np.uint8 and frames.std() > 1.0  # not a blank video


def test_table_output_without_json() -> None:
    args = ["sim", "rollout", "--episodes", "1", "--seed", "3", "--profile", "smoke"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "MASD" in result.stdout and "success" in result.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--policy", "act"], "unknown policy 'act'"),
        (["--scenario", "no_such_scenario"], "unknown scenario 'no_such_scenario'"),
        (["--video", "out.avi"], "expected a path ending in .mp4"),
    ],
)
def test_bad_choices_are_clear_errors(args: list[str], message: str) -> None:
    result = runner.invoke(app, ["sim", "rollout", "--profile", "smoke", *args])
    assert result.exit_code != 0
    assert message in result.output


def test_side_by_side_orders_the_cameras_and_video_keeps_the_size(tmp_path: Path) -> None:
    h, w = 16, 20
    images = {
        name: np.full((h, w, 3), 40 * (i + 1), np.uint8) for i, name in enumerate(CAMERA_NAMES)
    }
    frame = side_by_side(dict(reversed(list(images.items()))))
    assert frame.shape == (h, 3 * w, 3)
    assert [frame[0, i * w, 0] for i in range(3)] == [40, 80, 120]  # CAMERA_NAMES order
    path = write_video(tmp_path / "v.mp4", [frame] * 5, fps=10)
    frames = np.stack(list(iio.imiter(path)))
    assert frames.shape == (5, h, 3 * w, 3)
    assert not list(tmp_path.glob(".*"))  # the temporary file was renamed into place


def test_console_json_stdout_is_one_json_object() -> None:
    """PyBullet prints to the process's stdout on connect; --json must still be pure JSON."""
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "pipeline.cli", "sim", "rollout", "--episodes", "1", "--seed", "1"]
    cmd += ["--json", "--no-rows", "--profile", "smoke"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["episodes"] == 1 and "per_episode" not in out
