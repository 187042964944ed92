"""`corract model summary` and bench/latency.py run end to end at the smoke profile."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from typer.testing import CliRunner

from pipeline.cli import app

REPO_ROOT = Path(__file__).resolve().parents[2]  # the code under test (bench/latency.py)


def test_model_summary_cli_reports_measured_shapes() -> None:
    res = CliRunner().invoke(
        app, ["model", "summary", "--policy", "corract", "--profile", "smoke", "--json"]
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert out["policy"] == "corract" and out["profile"] == "smoke"
    # smoke: 48x64 images, ResNet-18 cut after layer3 -> 3x4x256 maps, 3 cameras
    assert out["features"]["global_front"] == [256, 3, 4]
    assert out["cost_volume"] == [3, 4, 3, 4]
    assert out["cnn_chain"] == [[3, 4], [2, 3]]
    assert out["cost_tokens"] == 3 * 4 * 2
    assert out["encoder_tokens"] == 3 * 12 + 2 + 24
    assert out["params"] > out["params_correlation"] > 0


def test_model_summary_unknown_policy_is_a_clear_error() -> None:
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "pipeline.cli",
            "model",
            "summary",
            "--policy",
            "nope",
            "--profile",
            "smoke",
        ],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
    )
    assert res.returncode == 2
    assert "unknown policy 'nope'" in res.stderr


def test_latency_bench_writes_its_json(tmp_path: Path) -> None:
    out = tmp_path / "lat.json"
    res = subprocess.run(
        [
            sys.executable,
            str(REPO_ROOT / "bench" / "latency.py"),
            "--profile",
            "smoke",
            "--policies",
            "act,corract",
            "--warmup",
            "2",
            "--rounds",
            "2",
            "--threads",
            "1",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    data = json.loads(out.read_text())
    assert data["control_period_ms"] == 100.0
    for name in ("act", "corract"):
        r = data["policies"][name]
        assert r["calls"] == 50 and 0 < r["median_ms"] <= r["p90_ms"]
        assert len(r["round_medians_ms"]) == 2  # interleaved: 25 calls per round each
    corr = data["policies"]["corract"]
    # F_{t-1} reused in the loop, across the rounds too: only the very first call misses
    assert (corr["cache_misses"], corr["cache_hits"]) == (1, 50 + 2 + 2 - 1)
    assert {"corract_over_act", "corract_over_act_paired"} <= set(data["targets"])
