"""Prefect flow `sweep`: a grid of DVC experiments (`evaluate_episodes`, one evaluation's
episodes fanned out as tasks, is pipeline/evaluate_flow.py).

Sweep (`corract sweep GRID`): the grid file is validated first (`corract.sweep.load_grid`: a bad
grid is an error before any server starts or anything runs). Each point is then one Prefect task
running `dvc exp run --temp -n <name>-<key> -S profile=P -S key=value ... [targets]`
(`point_command`) in the project, with the sweep's id and the point in the environment
(CORRACT_SWEEP_ID, CORRACT_SWEEP_POINT: the stages' MLflow runs tag themselves with
`pipeline.tracking.sweep_tags`) and MLFLOW_TRACKING_URI set to the project's store (a `--temp`
copy would otherwise track into itself). A point whose experiment exists on the current
baseline commit is skipped; one the sweep's manifest holds with an unchanged fingerprint is kept
(pipeline/manifest.py); any other runs, its unchanged stages restored from DVC's run cache.
As each point ends, the flow reads its metrics (`dvc exp show --json`; only the files its
stages wrote, `corract.sweep.point_metrics`) and rewrites the manifest with every point ended so
far, so a sweep stopped midway keeps its finished points; at the end it logs one MLflow run per
point (`sweep-<exp>`, kind sweep-point, the overrides as params; not twice for one sweep and
point).
Each point's DVC output goes to `results/sweep-logs/<sweep id>/<exp>.log`.

Task runners (pipeline/task_runners.py): threads (default) or processes on this machine,
`workers` points at a time; a Dask cluster (prefect-dask): a scheduler's address, or without one a
LocalCluster of `workers` processes on 127.0.0.1; Ray (prefect-ray, not installed here): a
cluster's address.
Every worker of a remote cluster needs the project checked out at the same path (a shared file
system) with dvc on its PATH: a point runs `dvc exp run` in `project` wherever its task lands.
Points that share this machine get cores // workers intra-op threads each (OMP_NUM_THREADS,
`RunnerSpec.point_threads`), unless the user set OMP_NUM_THREADS.

No training happens in a Prefect task's process: a point's stages run in `dvc exp run`'s own
processes, and multi-GPU training (Lightning DDP) is launched by its stage command (torchrun,
srun), never by `Trainer.fit` inside a task (this module imports neither torch nor Lightning).

Without PREFECT_API_URL a flow runs against a temporary local server (127.0.0.1) with its
database under PREFECT_HOME (`.prefect/` of the project, pipeline/__init__.py).
"""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from prefect import flow, get_run_logger, task
from prefect.cache_policies import NO_CACHE
from prefect.futures import as_completed

import pipeline  # noqa: F401  (telemetry defaults, PREFECT_HOME)
from corract.runner import RunnerSpec
from corract.sweep import (
    TAG_POINT,
    TAG_SWEEP,
    Point,
    Sweep,
    dvc_params,
    load_grid,
)
from pipeline.manifest import (  # noqa: F401  (MANIFEST_DIR, manifest_path: this module's API too)
    MANIFEST_DIR,
    dvc_command,
    exp_metrics,
    kept_points,
    manifest_path,
    point_entry,
    point_fingerprint,
    stage_closure,
    write_manifest,
)
from pipeline.task_runners import run_flow

SWEEP_ID_ENV = "CORRACT_SWEEP_ID"
SWEEP_POINT_ENV = "CORRACT_SWEEP_POINT"
LOG_DIR = Path("results") / "sweep-logs"
LOCK_RETRIES = 5  # `dvc exp run` starts that found DVC's repository lock held by another point


# ------------------------------------------------------------------------ git, dvc, mlflow
def _git(project: str | os.PathLike, *args: str) -> str:
    out = subprocess.run(["git", *args], cwd=project, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"git {' '.join(args)} in {project}: {out.stderr.strip()}")
    return out.stdout.strip()


def baseline(project: str | os.PathLike) -> str:
    """The commit experiments are based on (HEAD)."""
    return _git(project, "rev-parse", "HEAD")


def exp_ref(project: str | os.PathLike, name: str, base: str | None = None) -> str | None:
    """The commit of experiment `name` on the baseline (default HEAD), None if there is none."""
    base = base or baseline(project)
    ref = f"refs/exps/{base[:2]}/{base[2:]}/{name}"
    return _git(project, "for-each-ref", "--format=%(objectname)", ref) or None


def project_tracking_uri(project: str | os.PathLike) -> str:
    """MLFLOW_TRACKING_URI, else the project's SQLite store (`paths.mlflow_db` of params.yaml)."""
    env = os.environ.get("MLFLOW_TRACKING_URI")
    if env:
        return env
    import yaml

    params = Path(project) / "params.yaml"
    raw = (yaml.safe_load(params.read_text()) if params.is_file() else None) or {}
    db = Path(((raw.get("paths") or {}).get("mlflow_db")) or "mlflow.db")
    db = db if db.is_absolute() else Path(project).resolve() / db
    return f"sqlite:///{db}"


# ---------------------------------------------------------------------------- one point
def point_env(
    point: Point, sweep_id: str, tracking: str | None = None, threads: int | None = None
) -> dict[str, str]:
    """The environment a point's `dvc exp run` runs in: this one, plus CORRACT_SWEEP_ID,
    CORRACT_SWEEP_POINT, MLFLOW_TRACKING_URI (`tracking`) and, with `threads`
    (`RunnerSpec.point_threads`), OMP_NUM_THREADS / MKL_NUM_THREADS unless already set."""
    env = {**os.environ, SWEEP_ID_ENV: sweep_id, SWEEP_POINT_ENV: point.env_json(sweep_id)}
    # the stages call `corract ...` and `python ...`: this environment's first on PATH
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    if tracking:
        env["MLFLOW_TRACKING_URI"] = tracking
    if threads is not None and "OMP_NUM_THREADS" not in os.environ:  # a user's setting wins
        env["OMP_NUM_THREADS"] = env["MKL_NUM_THREADS"] = str(threads)
    return env


def point_command(
    point: Point, profile: str, targets: Sequence[str], dvc: Sequence[str] | None = None
) -> list[str]:
    """The `dvc exp run` command line of one point.

    No --allow-missing: DVC checks a stage's cached outputs out into the --temp copy and skips
    the stage, so a point whose params equal the workspace's (sweeps/seeds.yaml's train.seed
    null) is restored, not retrained; with --allow-missing a stage whose outputs are in no cache
    (a fresh clone's record) was skipped too, and the next stage failed on the missing file.
    """
    cmd = [*(dvc or dvc_command()), "exp", "run", "--temp"]
    return [*cmd, "-n", point.exp_name, *point.set_args(profile), *targets]


def run_point(
    point: Point,
    sweep_id: str,
    profile: str,
    targets: Sequence[str],
    project: str,
    dvc: Sequence[str] | None = None,
    tracking: str | None = None,
    log_dir: str | None = None,
    threads: int | None = None,
) -> dict[str, Any]:
    """Run one point as a DVC experiment unless it exists; returns its outcome.

    `point_command` in `project`, in `point_env`'s environment; the output goes to
    `<log_dir>/<exp>.log`. Raises RuntimeError (with the last lines of the output) if the
    experiment fails.
    """
    start = time.monotonic()
    base = baseline(project)
    rev = exp_ref(project, point.exp_name, base)
    outcome = {
        "index": point.index,
        "key": point.key,
        "exp_name": point.exp_name,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
        "baseline": base,  # HEAD when the point started: its experiment's base commit
    }
    if rev is not None:
        return {**outcome, "status": "skipped", "rev": rev, "seconds": 0.0}
    cmd = point_command(point, profile, targets, dvc)
    env = point_env(point, sweep_id, tracking, threads)
    log = Path(log_dir or Path(project) / LOG_DIR / sweep_id) / f"{point.exp_name}.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    for attempt in range(LOCK_RETRIES + 1):
        proc = subprocess.run(
            cmd, cwd=project, env=env, capture_output=True, text=True, check=False
        )
        with log.open("a") as f:
            f.write(f"$ {' '.join(cmd)}\n{proc.stdout}{proc.stderr}\n")
        rev = exp_ref(project, point.exp_name, base)
        if proc.returncode == 0 and rev is not None:
            break
        locked = "Unable to acquire lock" in proc.stdout + proc.stderr
        if not locked or rev is not None or attempt == LOCK_RETRIES:
            tail = "\n".join((proc.stdout + proc.stderr).strip().splitlines()[-15:])
            raise RuntimeError(
                f"point {point.index} ({point.exp_name}): `{' '.join(cmd)}` exited with "
                f"{proc.returncode} (full output: {log}):\n{tail}"
            )
        time.sleep(2.0 * (attempt + 1))  # another point holds DVC's lock while it starts
    return {**outcome, "status": "ran", "rev": rev, "seconds": round(time.monotonic() - start, 3)}


@task(name="sweep-point", cache_policy=NO_CACHE)
def point_task(
    point: Point,
    sweep_id: str,
    profile: str,
    targets: Sequence[str],
    project: str,
    dvc: Sequence[str] | None,
    tracking: str | None,
    threads: int | None = None,
) -> dict[str, Any]:
    """A Prefect task per point (`run_point`)."""
    logger = get_run_logger()
    logger.info("point %d %s: %s", point.index, point.exp_name, point.overrides)
    out = run_point(point, sweep_id, profile, targets, project, dvc, tracking, threads=threads)
    logger.info("point %d %s: %s (%.1f s)", point.index, out["exp_name"], out["status"],
                out["seconds"])  # fmt: skip
    return out


_METRIC_KEY = re.compile(r"[^\w\-. /]")


def _metric_items(metrics: dict[str, Any]) -> dict[str, float]:
    from corract.sweep_summary import _flat_numbers

    items = {}
    for file, data in metrics.items():
        if isinstance(data, dict):
            stem = file.removesuffix(".json").removesuffix(".yaml")
            for name, value in _flat_numbers(data).items():
                items[_METRIC_KEY.sub("_", f"{stem}/{name}")[:250]] = value
    return items


def log_point_runs(uri: str, sweep: Sweep, points: list[dict[str, Any]]) -> list[str]:
    """One MLflow run per point (none for a point this sweep has logged already): its ids."""
    from mlflow import MlflowClient
    from mlflow.entities import Metric, Param

    from pipeline import tracking

    exp_id = tracking.ensure_experiment(uri)
    client = MlflowClient(tracking_uri=uri)
    done = {
        r.data.tags.get(TAG_POINT)
        for r in client.search_runs(
            [exp_id],
            filter_string=f"tags.`{TAG_SWEEP}` = '{sweep.sweep_id}' and tags.kind = 'sweep-point'",
            max_results=10_000,
        )
        if r.info.status == "FINISHED"
    }
    ids = []
    now = int(time.time() * 1000)
    for p in points:
        if p["key"] in done or p.get("status") == "failed":
            continue
        run = client.create_run(
            exp_id,
            run_name=f"sweep-{p['exp_name']}",
            tags={
                TAG_SWEEP: sweep.sweep_id,
                TAG_POINT: p["key"],
                "corract.sweep_exp": p["exp_name"],
                "kind": "sweep-point",
                "profile": sweep.profile,
                "dvc_rev": p.get("rev") or "",
                "git_commit": p.get("baseline") or "",
            },
        )
        params = [Param(k, json.dumps(v)[:6000]) for k, v in p["overrides"].items()]
        params.append(Param("profile", sweep.profile))
        metrics = [Metric(k, v, now, 0) for k, v in _metric_items(p.get("metrics") or {}).items()]
        for i in range(0, max(len(metrics), 1), 900):  # MLflow takes 1000 entities per batch
            client.log_batch(
                run.info.run_id, metrics=metrics[i : i + 900], params=params if i == 0 else []
            )
        client.set_terminated(run.info.run_id)
        ids.append(run.info.run_id)
    return ids


# ------------------------------------------------------------------------------- the sweep
@flow(name="corract-sweep", log_prints=True)
def sweep(
    grid: str,
    project: str = ".",
    check_points: bool = True,
    dvc: list[str] | None = None,
    threads: int | None = None,
) -> dict[str, Any]:
    """Run every point of GRID as a DVC experiment (see the module docstring); the manifest.
    `threads`: each point's OMP_NUM_THREADS (`RunnerSpec.point_threads`; None: torch's default)."""
    logger = get_run_logger()
    project = str(Path(project).resolve())
    s = load_grid(grid, project, check_points=check_points)  # a bad grid: nothing runs
    uri = project_tracking_uri(project)
    from pipeline import tracking

    tracking.ensure_experiment(uri)  # before parallel stages open the store
    base = baseline(project)
    logger.info("sweep %s: %d points on %s", s.sweep_id, len(s.points), base[:12])
    paths, lock = stage_closure(project, s.targets)
    fingerprints = {
        p.key: point_fingerprint(project, dvc_params(project, p.set_args(s.profile)[1::2]),
                                 paths, lock)
        for p in s.points
    }  # fmt: skip
    before = kept_points(project, s.sweep_id)
    kept = {
        p.key: {**before[p.key], "index": p.index, "status": "kept"}
        for p in s.points
        if p.key in before
        and before[p.key]["fingerprint"] == fingerprints[p.key]
        and exp_ref(project, p.exp_name, base) is None  # its experiment here is the fresher
    }
    for k in kept.values():
        run_on = str(k.get("baseline"))[:12]
        logger.info("point %d %s: kept from the manifest (run on %s; nothing it is made of has "
                    "changed since)", k["index"], k["exp_name"], run_on)  # fmt: skip
    futures = {
        p.key: point_task.with_options(task_run_name=f"point-{p.index}-{p.exp_name}").submit(
            p, s.sweep_id, s.profile, list(s.targets), project, dvc, uri, threads
        )
        for p in s.points
        if p.key not in kept
    }
    # the manifest is rewritten as each point ends, so a sweep stopped midway (Ctrl-C, the end of
    # a sitting) keeps the points it finished for the next run's `kept`
    done, errors = dict(kept), []
    keys = {id(f): k for k, f in futures.items()}
    for future in as_completed(list(futures.values())):
        p = next(q for q in s.points if q.key == keys[id(future)])
        try:
            out = future.result()
        except Exception as err:
            errors.append(str(err))
            out = {"index": p.index, "key": p.key, "exp_name": p.exp_name, "status": "failed",
                   "error": str(err)[-4000:]}  # fmt: skip
        done[p.key] = point_entry(project, p, out, base, fingerprints[p.key], dvc)
        write_manifest(project, s, [done[q.key] for q in s.points if q.key in done])
    points = [done[p.key] for p in s.points]
    log_point_runs(uri, s, points)
    path = write_manifest(project, s, points)
    ran = sum(p["status"] == "ran" for p in points)
    skipped = sum(p["status"] in ("skipped", "kept") for p in points)
    logger.info("sweep %s: %d ran, %d skipped or kept, %d failed -> %s",
                s.sweep_id, ran, skipped, len(errors), path)  # fmt: skip
    if errors:
        raise RuntimeError(
            f"sweep {s.sweep_id}: {len(errors)} of {len(points)} point(s) failed "
            f"(manifest {path}):\n" + "\n".join(errors)
        )
    return {"sweep_id": s.sweep_id, "manifest": str(path), "points": points}


def run_sweep(
    grid: str | os.PathLike,
    project: str | os.PathLike = ".",
    runner: RunnerSpec | None = None,
    dvc: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Validate GRID, then run the `sweep` flow with its task runner (`runner`, else the grid
    file's). A bad grid raises ConfigError before Prefect starts anything."""
    s = load_grid(grid, project)
    spec = runner or s.runner
    return run_flow(
        sweep,
        spec,
        name=f"sweep-{s.sweep_id}",
        grid=str(Path(s.source).resolve()),
        project=str(Path(project).resolve()),
        check_points=False,  # just done
        dvc=list(dvc) if dvc else None,
        threads=spec.point_threads(),
    )


def sweep_runs(project: str | os.PathLike, sweep_id: str, source: str = "auto") -> Any:
    """The runs of a sweep, in the layout `corract.sweep_summary.sweep_summary` reads.

    source "manifest": the metrics files of every point (results/sweeps/<id>.json; a file with
    `policy` and `scenario` entries, as corract's evaluation metrics have, is one row of that
    policy and scenario); "mlflow": the tracking store's runs tagged with the sweep's id (the
    stages' runs, once they set `pipeline.tracking.sweep_tags`; not the sweep-point runs);
    "auto": the manifest if there is one.
    """
    from corract.sweep_summary import runs_frame

    path = manifest_path(project, sweep_id)
    if source not in ("auto", "manifest", "mlflow"):
        raise ValueError(f"source: expected auto, manifest or mlflow, got {source!r}")
    if source == "manifest" or (source == "auto" and path.is_file()):
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no manifest of sweep {sweep_id!r}")
        return runs_frame(json.loads(path.read_text()))
    import mlflow

    from pipeline import tracking

    uri = project_tracking_uri(project)
    mlflow.set_tracking_uri(uri)
    runs = mlflow.search_runs(
        experiment_names=[tracking.EXPERIMENT],
        filter_string=f"tags.`{TAG_SWEEP}` = '{sweep_id}'",
        max_results=50_000,
    )
    if len(runs) and "tags.kind" in runs.columns:
        runs = runs[runs["tags.kind"] != "sweep-point"]
    if not len(runs):
        raise FileNotFoundError(f"{uri}: no runs tagged {TAG_SWEEP}={sweep_id!r}")
    return runs


def point_status(project: str | os.PathLike, s: Sweep) -> list[tuple[Point, str | None]]:
    """Each point and its experiment's commit on the current baseline, else "kept" (the sweep's
    manifest holds it with an unchanged fingerprint), else None (it would run)."""
    base = baseline(project)
    before = kept_points(project, s.sweep_id)
    if before:
        paths, lock = stage_closure(project, s.targets)
    out: list[tuple[Point, str | None]] = []
    for p in s.points:
        rev = exp_ref(project, p.exp_name, base)
        if rev is None and p.key in before:
            params = dvc_params(project, p.set_args(s.profile)[1::2])
            if before[p.key]["fingerprint"] == point_fingerprint(project, params, paths, lock):
                rev = "kept"
        out.append((p, rev))
    return out
