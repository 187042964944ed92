"""`corract data ...`: the commands a DVC stage runs, and their failure mode."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import h5py
from typer.testing import CliRunner

from pipeline.cli import app


def test_ingest_pairs_info(episodes: list[Path], tmp_path: Path) -> None:
    runner = CliRunner()
    store, pairs = tmp_path / "s.zarr", tmp_path / "p.zarr"
    res = runner.invoke(app, ["data", "ingest", str(episodes[0].parent), "--out", str(store)])
    assert res.exit_code == 0, res.output
    res = runner.invoke(
        app, ["data", "pairs", "--store", str(store), "--out", str(pairs), "--profile", "smoke"]
    )
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["data", "info", str(pairs)])
    info = json.loads(res.stdout)
    assert info["format"] == "corract.pairs" and info["n_episodes"] == len(episodes)
    # sharded: a metadata file and a data file per array (about 30), never a file per frame
    assert info["files"] < 2 * len(list(pairs.rglob("zarr.json"))) + 4
    assert info["bytes_on_disk"] > 0


def test_bad_input_exits_non_zero_naming_file_and_field(
    episodes: list[Path], tmp_path: Path
) -> None:
    with h5py.File(episodes[2], "r+") as f:
        del f["observations/images/global_side"]
    out = tmp_path / "s.zarr"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pipeline.cli",
            "data",
            "ingest",
            str(episodes[0].parent),
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode != 0
    assert f"{episodes[2]}: /observations/images/global_side: missing" in proc.stderr
    assert not out.exists()
