"""The whole pipeline at the smoke profile: `make repro` in a temporary copy, timed per stage.

    .venv/bin/python bench/smoke_repro.py --out results/bench/smoke_repro.json

It copies the repository's files (tracked, and untracked ones git does not ignore: the code as it
stands, never data/, models/ or mlflow.db) into a temporary folder, composes the smoke profile
there (`corract params use smoke`), removes the copy's dvc.lock so that every stage runs, runs
`make repro` (as the README says, with this interpreter's venv) and then `dvc repro`, and
writes the wall time of each stage (from the moment DVC announces it to the next announcement:
where `make repro` runs two stages at once, that times the schedule, not the stage), the
total, and the time of the second, no-op run.
Targets (issue 8/9): the smoke pipeline in at most 300 s on the 2-core machine, a second
`dvc repro` in at most 15 s. The repository itself is never written to.
tests/test_pipeline_smoke.py runs the same functions and checks what the run produced (not how
long it took).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TARGET_SECONDS = 300.0
TARGET_NOOP_SECONDS = 15.0
STAGE_LINE = re.compile(r"^Running stage '([^']+)'")


def copy_repository(dst: Path, root: Path = ROOT) -> Path:
    """Copy `root`'s files that git tracks or would track (not ignored) into `dst`; git init it.

    DVC wants a git repository; no commit is needed for `dvc repro`.
    """
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=root,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split("\0")
    for rel in filter(None, listed):
        src = root / rel
        if src.is_file():  # a tracked file deleted in the work tree is not copied
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / rel)
    subprocess.run(["git", "init", "-q"], cwd=dst, check=True)
    return dst


def repository_state(root: Path = ROOT) -> str:
    """`git status --porcelain` and params.yaml: what a test in a copy must leave unchanged."""
    status = subprocess.run(
        ["git", "status", "--porcelain"], cwd=root, capture_output=True, text=True, check=True
    ).stdout
    return status + (root / "params.yaml").read_text()


def copy_env(copy: Path) -> dict[str, str]:
    """Environment for commands in the copy: its own code, this interpreter's tools on PATH, no
    profile or tracking server inherited from the caller."""
    bindir = str(Path(sys.executable).parent)  # corract and dvc beside this interpreter
    env = {
        **os.environ,
        "PATH": f"{bindir}{os.pathsep}{os.environ.get('PATH', '')}",
        "PYTHONPATH": str(copy),
        "DVC_NO_ANALYTICS": "1",
    }
    for var in ("CORRACT_PROFILE", "MLFLOW_TRACKING_URI"):
        env.pop(var, None)
    return env


def run(args: list[str], cwd: Path, env: dict, timeout: float = 600) -> str:
    """Run a command; its stdout, or AssertionError with its output when it fails."""
    res = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    if res.returncode != 0:
        raise AssertionError(
            f"{' '.join(args)} (exit {res.returncode}):\n{res.stdout}\n{res.stderr}"
        )
    return res.stdout


def make_repro_command() -> list[str]:
    """`make repro` as a user types it, with this interpreter's venv as the Makefile's VENV.

    `-o` marks the venv's install stamp as up to date, so the copy never reinstalls the project
    (an editable install would then point at the copy).
    """
    venv = Path(sys.executable).parent.parent
    return [
        "make",
        "--no-print-directory",
        f"VENV={venv}",
        "-o",
        f"{venv}/.corract-installed",
        "repro",
    ]


def timed_repro(copy: Path, env: dict, cmd: list[str] | None = None, timeout: float = 1800) -> dict:
    """`cmd` (default `dvc repro`) in `copy`: its output, the stages it ran with their seconds,
    and the total. A stage's seconds run from its announcement to the next one's, so where
    `make repro` runs two stages at once they time the schedule, not the stage."""
    cmd = cmd or ["dvc", "repro"]
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd,
        cwd=copy,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: list[str] = []
    starts: list[tuple[str, float]] = []
    assert proc.stdout is not None
    for line in proc.stdout:  # announcements arrive as the stages start
        lines.append(line)
        m = STAGE_LINE.match(line.strip())
        if m:
            starts.append((m.group(1), time.perf_counter() - t0))
            print(f"{starts[-1][1]:7.1f} s  {m.group(1)}", file=sys.stderr, flush=True)
        if time.perf_counter() - t0 > timeout:
            proc.kill()
            break
    rc = proc.wait()
    total = time.perf_counter() - t0
    output = "".join(lines)
    if rc != 0:
        raise AssertionError(f"{' '.join(cmd)} (exit {rc}) in {copy}:\n{output[-20000:]}")
    ends = [t for _, t in starts[1:]] + ([total] if starts else [])
    stages = {name: round(end - start, 1) for (name, start), end in zip(starts, ends, strict=True)}
    return {"output": output, "stages": stages, "seconds": round(total, 1)}


def smoke_pipeline(workdir: Path) -> dict:
    """Copy, compose smoke, `make repro`, then `dvc repro` (which must run nothing). Returns
    both runs and the copy's path."""
    copy = copy_repository(workdir / "repo")
    (copy / "dvc.lock").unlink(missing_ok=True)  # from nothing: every stage runs
    env = copy_env(copy)
    run(["corract", "params", "use", "smoke"], copy, env)
    first = timed_repro(copy, env, make_repro_command())
    second = timed_repro(copy, env)
    return {"copy": copy, "env": env, "first": first, "second": second}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("results/bench/smoke_repro.json"))
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from corract.data.atomic import atomic_file

    with tempfile.TemporaryDirectory(prefix="smoke_repro_") as tmp:
        res = smoke_pipeline(Path(tmp))
    first, second = res["first"], res["second"]
    by_kind: dict[str, float] = {}
    for name, sec in first["stages"].items():
        kind = name.split("@")[0]
        by_kind[kind] = round(by_kind.get(kind, 0.0) + sec, 1)
    out = {
        "profile": "smoke",
        "cpu_count": os.cpu_count(),
        "seconds": first["seconds"],
        "target_seconds": TARGET_SECONDS,
        "meets_target": first["seconds"] <= TARGET_SECONDS,
        "stages": first["stages"],
        "seconds_by_stage_kind": by_kind,
        "noop_seconds": second["seconds"],
        "noop_target_seconds": TARGET_NOOP_SECONDS,
        "noop_ran_stages": sorted(second["stages"]),
        "noop_meets_target": second["seconds"] <= TARGET_NOOP_SECONDS and not second["stages"],
    }
    with atomic_file(args.out) as tmp_path:
        tmp_path.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps({k: v for k, v in out.items() if k != "stages"}, indent=2))


if __name__ == "__main__":
    main()
