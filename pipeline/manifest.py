"""A sweep's record: its manifest `results/sweeps/<sweep id>.json` (pipeline/flows.py rewrites it
as each point ends; `corract sweep summary` and the report read it) and the fingerprints
that let a rerun keep a finished point from it instead of running it again.

A manifest is tracked by git, so its points outlive DVC's experiment refs (which belong to one
baseline commit) and the DVC cache and MLflow store of one workspace: a point whose fingerprint
is unchanged is kept across commits, clones and machines.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from corract.sweep import Point, Sweep, point_metrics

MANIFEST_DIR = Path("results") / "sweeps"


def manifest_path(project: str | os.PathLike, sweep_id: str) -> Path:
    return Path(project) / MANIFEST_DIR / f"{sweep_id}.json"


def stage_closure(
    project: str | os.PathLike, targets: Sequence[str]
) -> tuple[list[str], dict[str, Any]]:
    """The target stages and every stage upstream of them (all stages without targets): the
    paths they depend on, and their entries of the project's dvc.lock."""
    import yaml
    from dvc.repo import Repo

    with Repo(str(project)) as repo:
        stages = (
            {st for t in targets for st in repo.stage.collect(t, with_deps=True)}
            if targets
            else set(repo.index.stages)
        )
        paths = sorted({str(d.def_path) for st in stages for d in st.deps} | {"dvc.yaml"})
        names = {st.addressing for st in stages}
    lock_file = Path(project) / "dvc.lock"
    lock = (yaml.safe_load(lock_file.read_text()) or {}) if lock_file.is_file() else {}
    entries = {n: e for n, e in (lock.get("stages") or {}).items() if n in names}
    return paths, entries


def point_fingerprint(
    project: str | os.PathLike, params: Any, paths: Sequence[str], lock: dict[str, Any]
) -> str:
    """What a point's results are made of, as one hash: its params (as `dvc exp run -S` composes
    them), the bytes of every file under `paths` that a `--temp` copy would hold (git's tracked
    and untracked-but-not-ignored files: code, dvc.yaml), and the dvc.lock entries of its stages
    (the committed data and models a restored stage stands on). Independent of commits, so a
    manifest's point stays valid across commits, clones and machines while these are unchanged.
    """
    import hashlib

    listed = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard", "--", *paths],
        cwd=project,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    h = hashlib.sha256(json.dumps([params, lock], sort_keys=True, default=str).encode())
    for name in sorted(set(listed.splitlines())):
        f = Path(project) / name
        if f.is_file():
            h.update(f"{name}\0".encode() + hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()[:16]


def kept_points(project: str | os.PathLike, sweep_id: str) -> dict[str, dict[str, Any]]:
    """The points of the sweep's manifest (results/sweeps/<id>.json) that finished, by key."""
    path = manifest_path(project, sweep_id)
    if not path.is_file():
        return {}
    try:
        points = json.loads(path.read_text()).get("points") or []
    except json.JSONDecodeError as err:
        raise RuntimeError(f"{path}: not valid JSON ({err}); move it away to rerun") from None
    return {
        p["key"]: p
        for p in points
        if p.get("status") in ("ran", "skipped", "kept") and p.get("fingerprint")
    }


def write_manifest(project: str | os.PathLike, sweep: Sweep, points: list[dict[str, Any]]) -> Path:
    """results/sweeps/<sweep id>.json, atomically."""
    from corract.data.atomic import atomic_file

    path = manifest_path(project, sweep.sweep_id)
    body = {
        "sweep_id": sweep.sweep_id,
        "name": sweep.name,
        "description": sweep.description,
        "grid": sweep.source,
        "profile": sweep.profile,
        "targets": list(sweep.targets),
        "swept": list(sweep.swept),
        "written": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "points": points,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path) as tmp:
        tmp.write_text(json.dumps(body, indent=2, default=str) + "\n")
    return path


def dvc_command() -> list[str]:
    """`dvc` of this interpreter's environment (not whatever is first on PATH)."""
    return [sys.executable, "-m", "dvc"]


def exp_metrics(
    project: str | os.PathLike, baseline: str, dvc: Sequence[str] | None = None
) -> dict[str, Any]:
    """{experiment name: {metrics file: its data}} of the experiments on the `baseline` commit
    (the sweep's start, not HEAD: a commit made while a sweep runs must not hide its points)."""
    proc = subprocess.run(
        [*(dvc or dvc_command()), "exp", "show", "--json", "--rev", baseline],
        cwd=project,
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        raise RuntimeError(
            f"dvc exp show --json --rev {baseline} in {project}: {proc.stderr.strip()[-2000:]}"
        )
    out: dict[str, Any] = {}
    for base in json.loads(proc.stdout or "[]"):
        for exp in base.get("experiments") or []:
            for rev in exp.get("revs") or []:
                name = rev.get("name") or exp.get("name")
                data = rev.get("data") or {}
                metrics = {
                    file: entry.get("data")
                    for file, entry in (data.get("metrics") or {}).items()
                    if isinstance(entry, dict) and "data" in entry
                }
                out[name] = {"rev": rev.get("rev"), "metrics": metrics}
    return out


def point_entry(
    project: str | os.PathLike,
    point: Point,
    outcome: dict[str, Any],
    baseline: str,
    fingerprint: str,
    dvc: Sequence[str] | None = None,
) -> dict[str, Any]:
    """A point's record in the manifest once it has ended: `outcome` (run_point's, or a failure)
    with its overrides, baseline commit (the point's own: a commit made while the sweep ran
    moves HEAD, and a point started after it is based there; else the sweep's), fingerprint
    (none for a failure: it must run again) and the metrics files its stages wrote
    (`corract.sweep.point_metrics`). A kept point's record is the manifest's own."""
    if outcome["status"] == "kept":
        return outcome
    baseline = outcome.get("baseline") or baseline
    metrics: dict[str, Any] = {}
    if outcome["status"] != "failed":
        found = exp_metrics(project, baseline, dvc).get(point.exp_name) or {}
        metrics = point_metrics(found.get("metrics") or {}, point.overrides)
    failed = outcome["status"] == "failed"
    return {**outcome, "overrides": point.overrides, "baseline": baseline,
            "fingerprint": None if failed else fingerprint, "metrics": metrics}  # fmt: skip
