"""One path rule: every command reads and writes the working directory, never the repository.

A `dvc exp run --temp` / `--queue` copy of the workspace runs the stage commands in the copy;
they must read the copy's params.yaml and write the copy's outputs and tracking database.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from corract.compose import write_params
from pipeline.cli import app

runner = CliRunner()


def _snapshot(root: Path) -> dict[str, float | None]:
    names = ["params.yaml", "results/limits.json", "mlflow.db", "mlartifacts", "data/pairs.zarr"]
    return {n: (root / n).stat().st_mtime if (root / n).exists() else None for n in names}


@pytest.fixture
def copy(tmp_path, monkeypatch) -> Path:
    """A working directory of its own with a smoke params.yaml (base mass 150 kg), as a
    `dvc exp run --temp` copy; the repository must be left as it was."""
    repo = Path.cwd()
    before = _snapshot(repo)
    work = tmp_path / "copy"
    work.mkdir()
    write_params(work / "params.yaml", "smoke", ["spacecraft.base_mass=150.0"])
    monkeypatch.chdir(work)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    yield work
    assert _snapshot(repo) == before  # nothing in the repository was modified or written


def test_commands_read_and_write_the_working_directory(copy: Path) -> None:
    res = runner.invoke(app, ["limits"])  # default --out results/limits.json
    assert res.exit_code == 0, res.output
    limits = json.loads((copy / "results" / "limits.json").read_text())
    assert limits["base_mass_kg"] == 150.0  # the copy's params.yaml, not the repository's

    # default paths.pairs and paths.store: the copy's data/, which has none
    res = runner.invoke(app, ["train", "run", "--policy", "act", "--no-track"])
    assert res.exit_code == 2
    assert "data/pairs.zarr: frame-pair cache not found" in res.output
    res = runner.invoke(app, ["data", "pairs"])
    assert res.exit_code != 0
    assert "data/episodes.zarr" in str(res.exception)


@pytest.mark.slow
def test_the_tracking_database_is_the_working_directorys(copy: Path) -> None:
    """MLflow's SQLite schema migration takes 5 to 60 s on this shared machine."""
    res = runner.invoke(app, ["train", "init-tracking"])
    assert res.exit_code == 0, res.output
    assert (copy / "mlflow.db").is_file() and (copy / "mlartifacts").is_dir()
    assert f"sqlite:///{copy / 'mlflow.db'}" in res.output
