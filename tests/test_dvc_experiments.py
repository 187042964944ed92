"""DVC experiments the way a DVC user runs them: `dvc exp run --queue -S ...`, `dvc queue start`.

A throwaway DVC project (git init, dvc init, this repository's conf/ with DVC's Hydra composition
enabled, a one-stage dvc.yaml whose command is `corract params show`, which reads ./params.yaml
and writes what it resolved as the stage's metrics) stands in for the pipeline, which would take
hours. Two experiments are queued at the smoke profile with different keys and run by two queue
workers, each in its own copy of the workspace.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from corract.compose import write_params

ROOT = Path(__file__).resolve().parents[1]


def _run(args: list[str], cwd: Path, env: dict, timeout: float = 300) -> str:
    res = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert res.returncode == 0, f"{' '.join(args)}:\n{res.stdout}\n{res.stderr}"
    return res.stdout


def _experiments(shown: list[dict]) -> dict[str, dict]:
    """`dvc exp show --json` -> experiment name -> its data (params, metrics)."""
    out = {}
    for baseline in shown:
        for exp in baseline.get("experiments") or []:
            for rev in exp.get("revs") or []:
                out[rev.get("name") or rev["rev"]] = rev["data"]
    return out


@pytest.fixture
def project(tmp_path: Path) -> tuple[Path, dict]:
    proj = tmp_path / "proj"
    proj.mkdir()
    bindir = str(Path(sys.executable).parent)  # dvc's queue workers are spawned as `dvc ...`
    env = {
        **os.environ,
        "PATH": f"{bindir}{os.pathsep}{os.environ.get('PATH', '')}",
        "PYTHONPATH": str(ROOT),  # the code under test, imported by the stage's command
        "DVC_NO_ANALYTICS": "1",
        "GIT_AUTHOR_NAME": "t",
        "GIT_AUTHOR_EMAIL": "t@example.com",
        "GIT_COMMITTER_NAME": "t",
        "GIT_COMMITTER_EMAIL": "t@example.com",
        "OMP_NUM_THREADS": "1",
    }
    env.pop("CORRACT_PROFILE", None)
    env.pop("MLFLOW_TRACKING_URI", None)
    _run(["git", "init", "-q", "-b", "main"], proj, env)
    # `dvc init` in its own process: DVC's in-process logger keeps the stream it first saw,
    # which pytest may since have closed (the suite's worker runs other modules first)
    _run([sys.executable, "-m", "dvc", "init", "-q"], proj, env)
    with (proj / ".dvc" / "config").open("a") as f:
        f.write("[core]\n    analytics = false\n[hydra]\n    enabled = true\n")
    shutil.copytree(ROOT / "conf", proj / "conf")
    write_params(proj / "params.yaml", conf_dir=proj / "conf")  # the defaults list's profile
    stage = {
        "stages": {
            "show": {
                "cmd": f"{sys.executable} -m pipeline.cli params show > resolved.json",
                "params": ["profile", "seed", "train.epochs", "sim.image_height"],
                "metrics": [{"resolved.json": {"cache": False}}],
            }
        }
    }
    (proj / "dvc.yaml").write_text(json.dumps(stage, indent=2))  # JSON is YAML
    _run(["git", "add", "-A"], proj, env)
    _run(["git", "commit", "-q", "-m", "baseline"], proj, env)
    return proj, env


@pytest.mark.slow
def test_queued_experiments_run_in_their_own_copies(project) -> None:
    proj, env = project
    dvc = [sys.executable, "-m", "dvc"]
    before = {p: (proj / p).read_text() for p in ("params.yaml", "dvc.yaml")}
    queued = {
        "smoke-e2": ["-S", "profile=smoke", "-S", "train.epochs=2"],
        "smoke-e3-s4": ["-S", "profile=smoke", "-S", "train.epochs=3", "-S", "seed=4"],
    }
    for name, sets in queued.items():
        _run([*dvc, "exp", "run", "--queue", "--name", name, *sets], proj, env)
    assert {p: (proj / p).read_text() for p in before} == before  # queueing restores them
    try:
        _run([*dvc, "queue", "start", "-j", "2"], proj, env)
        deadline = time.monotonic() + 600  # a shared, loaded 2-core machine: minutes
        while True:
            status = _run([*dvc, "queue", "status"], proj, env)
            if not any(s in status for s in ("Queued", "Running")):
                break
            assert time.monotonic() < deadline, f"queue still busy:\n{status}"
            time.sleep(5)
    except BaseException:  # the workers are detached: stop them (idle, they stop by themselves)
        subprocess.run([*dvc, "queue", "stop", "--kill"], cwd=proj, env=env, capture_output=True)
        raise
    assert status.count("Success") == 2, status
    shown = json.loads(_run([*dvc, "exp", "show", "--json"], proj, env))

    exps = _experiments(shown)
    assert set(exps) >= set(queued), sorted(exps)
    for name, (epochs, seed) in {"smoke-e2": (2, 0), "smoke-e3-s4": (3, 4)}.items():
        metrics = exps[name]["metrics"]["resolved.json"]  # a git-tracked metrics file
        assert "data" in metrics, metrics
        metrics = metrics["data"]
        # -S profile=smoke switched the whole profile; -S train.epochs won over the profile
        assert metrics["profile"] == "smoke" and metrics["sim"]["image_height"] == 48, name
        assert (metrics["train"]["epochs"], metrics["seed"]) == (epochs, seed), name
        params = exps[name]["params"]["params.yaml"]["data"]
        assert (params["profile"], params["train"]["epochs"]) == ("smoke", epochs), name
    # the workspace: untouched (its params, no stage output; the runs were in copies)
    assert {p: (proj / p).read_text() for p in before} == before
    assert not (proj / "resolved.json").exists()
    assert _run(["git", "status", "--porcelain"], proj, env).strip() == ""
