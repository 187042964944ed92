"""MLflow: the one place that knows the tracking URI, the experiment and how runs are named.

- Tracking URI: `MLFLOW_TRACKING_URI` if set (a user can point at an MLflow server), otherwise
  `sqlite:///<cwd>/<paths.mlflow_db>` (MLflow 3.18 refuses the old ./mlruns file store): the
  working directory's, like every path (a `dvc exp run --temp` copy tracks into its own).
- Experiment: "corract". For a SQLite store its artifacts live in `mlartifacts/` beside the
  database file (in the working directory by default); a server decides for itself.
- Runs: `train-<policy>-<profile>-s<seed>`, with the flattened configuration as params.

`ensure_experiment` creates the database and the experiment under a file lock, so parallel
writers (DVC matrix stages, sweeps) never race on the SQLite schema migration.
"""

from __future__ import annotations

import dataclasses
import fcntl
import functools
import os
import subprocess
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlparse

import pipeline  # noqa: F401  (telemetry defaults before mlflow is imported)
from corract.config import Params

EXPERIMENT = "corract"
ARTIFACT_DIR = "mlartifacts"


def tracking_uri(params: Params) -> str:
    """The tracking URI: env MLFLOW_TRACKING_URI, else the SQLite database `paths.mlflow_db`
    (relative to the current working directory)."""
    env = os.environ.get("MLFLOW_TRACKING_URI")
    if env:
        return env
    db = Path(params.paths.mlflow_db)
    db = db if db.is_absolute() else Path.cwd() / db
    return f"sqlite:///{db}"


def sqlite_path(uri: str) -> Path | None:
    """The database file of a `sqlite:///...` URI, None for any other store."""
    parsed = urlparse(uri)
    if parsed.scheme != "sqlite":
        return None
    # sqlite:////abs/path -> path "//abs/path"; sqlite:///rel -> "/rel" (relative to the cwd)
    path = unquote(parsed.path)
    return Path(path[1:]) if path.startswith("//") else Path(path.lstrip("/"))


def artifact_location(uri: str) -> str | None:
    """Artifact root for a new experiment: `mlartifacts/` beside a SQLite database."""
    db = sqlite_path(uri)
    return (db.resolve().parent / ARTIFACT_DIR).as_uri() if db is not None else None


def ensure_experiment(uri: str, name: str = EXPERIMENT) -> str:
    """Create the tracking database and the experiment if missing; return the experiment id."""
    from mlflow import MlflowClient
    from mlflow.exceptions import MlflowException

    db = sqlite_path(uri)
    # The lock lives in the (git-ignored) artifact folder beside the database.
    lock_path = db.resolve().parent / ARTIFACT_DIR / ".create.lock" if db is not None else None
    if lock_path is not None:
        lock_path.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_path or os.devnull, "a") as lock:
        if lock_path is not None:
            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        client = MlflowClient(tracking_uri=uri)
        exp = client.get_experiment_by_name(name)
        if exp is not None:
            return exp.experiment_id
        try:
            return client.create_experiment(name, artifact_location=artifact_location(uri))
        except MlflowException:
            # another process (e.g. against a server) created it first
            exp = client.get_experiment_by_name(name)
            if exp is None:
                raise
            return exp.experiment_id


def run_name(kind: str, policy: str, profile: str, seed: int) -> str:
    """`train-act-cpu-s0`."""
    return f"{kind}-{policy}-{profile}-s{seed}"


def git_commit() -> str | None:
    """HEAD of the git repository holding the working directory, with `-dirty` if tracked files
    changed; None outside git. Asked once per working directory and process (a run's params,
    tags and summary all carry it)."""
    return _git_commit(os.getcwd())


@functools.lru_cache(maxsize=8)
def _git_commit(cwd: str) -> str | None:
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return head + ("-dirty" if dirty else "")


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = dataclasses.asdict(value)
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    else:
        out[prefix] = value


def flat_params(params: Params, policy: str, **extra: Any) -> dict[str, Any]:
    """The run's params: the policy's config, train, data, profile, seed, git commit."""
    out: dict[str, Any] = {
        "policy_name": policy,
        "profile": params.profile,
        "seed": params.train_seed,
        "data_seed": params.seed,
        "git_commit": git_commit() or "unknown",
        "params_file": params.source,
    }
    _flatten("policy", params.policy_config(policy), out)
    _flatten("train", params.train, out)
    _flatten("data", params.data, out)
    _flatten("inference", params.inference, out)
    out.update(extra)
    return out


def make_logger(params: Params, policy: str, kind: str = "train", run_id: str | None = None) -> Any:
    """Lightning's MLFlowLogger for a run of `policy`, the experiment created beforehand.

    `run_id`: log on to that run (a resumed training's), marked RUNNING again; when the store
    has no such run (another store, or it was deleted) a new run starts, and this says so.
    """
    from lightning.pytorch.loggers import MLFlowLogger
    from mlflow import MlflowClient
    from mlflow.exceptions import MlflowException

    uri = tracking_uri(params)
    ensure_experiment(uri)
    if run_id is not None:
        client = MlflowClient(tracking_uri=uri)
        try:
            client.get_run(run_id)
        except MlflowException:
            print(f"MLflow run {run_id} of the resumed checkpoint is not in {uri}: a new run")
        else:
            client.update_run(run_id, status="RUNNING")
            return MLFlowLogger(tracking_uri=uri, run_id=run_id, log_model=False)
    return MLFlowLogger(
        experiment_name=EXPERIMENT,
        run_name=run_name(kind, policy, params.profile, params.train_seed),
        tracking_uri=uri,
        tags=run_tags(params, kind, policy),
        log_model=False,  # the policy checkpoint is logged explicitly by `log_result`
    )


def log_result(logger: Any, metrics: dict[str, Any], files: list[Path]) -> None:
    """Log the final metrics (as `final/<name>`) and the files as artifacts of the logger's run."""
    client, run_id = logger.experiment, logger.run_id
    for key, value in metrics.items():
        if isinstance(value, int | float) and not isinstance(value, bool):
            client.log_metric(run_id, f"final/{key}", float(value))
    for path in files:
        client.log_artifact(run_id, str(path))


def _dvc_ancestor() -> str | None:
    """`<pid>-<start time>` of the `dvc` process this command runs under (one `dvc repro`), if any.

    DVC starts each stage's command in a shell of its own process; every stage of one `dvc
    repro` therefore shares this ancestor, and no other run does (the start time makes a reused
    pid distinct).
    """
    import psutil

    try:
        proc = psutil.Process().parent()
        while proc is not None:
            cmd = proc.cmdline()
            if any(Path(part).name == "dvc" for part in cmd[:2]):
                return f"{proc.pid}-{int(proc.create_time())}"
            proc = proc.parent()
    except (psutil.Error, OSError):
        return None
    return None


def pipeline_run_id() -> str:
    """The id shared by every run of one pipeline invocation (the `corract.pipeline_run` tag).

    In order: `CORRACT_PIPELINE_RUN` (set it to group runs yourself, e.g. a sweep or a cluster
    job), the experiment of `dvc exp run` (`DVC_EXP_NAME`, set by DVC), the `dvc repro` process
    the stage runs under, else this process alone.
    """
    if env := os.environ.get("CORRACT_PIPELINE_RUN"):
        return env
    if exp := os.environ.get("DVC_EXP_NAME"):
        return f"exp-{exp}"
    if dvc := _dvc_ancestor():
        return f"dvc-{dvc}"
    import psutil

    return f"proc-{os.getpid()}-{int(psutil.Process().create_time())}"


def run_tags(params: Params, kind: str, policy: str) -> dict[str, str]:
    """Tags every corract run carries, so runs can be filtered and grouped in `mlflow ui`."""
    tags = {
        "corract.kind": kind,
        "corract.policy": policy,
        "corract.profile": params.profile,
        "corract.pipeline_run": pipeline_run_id(),
        "mlflow.source.git.commit": git_commit() or "unknown",
    }
    for env, tag in (
        ("DVC_STAGE", "dvc.stage"),
        ("DVC_EXP_NAME", "dvc.experiment"),
        ("DVC_EXP_BASELINE_REV", "dvc.baseline_rev"),
    ):
        if value := os.environ.get(env):
            tags[tag] = value
    tags.update(sweep_tags())
    return tags


def pairs_dataset(pairs: Path) -> Any:
    """The frame-pair cache as an MLflow dataset (its path and fingerprint), for `log_input`.

    The digest hashes the cache's attributes, which name the store it was built from (with that
    store's fingerprint) and every setting that shaped it, so two runs on the same cache share it.
    """
    import hashlib
    import json

    from mlflow.data.meta_dataset import MetaDataset
    from mlflow.data.sources import LocalArtifactDatasetSource

    from corract.data.pairs import open_pairs

    attrs = dict(open_pairs(pairs).attrs)
    digest = hashlib.sha256(json.dumps(attrs, sort_keys=True, default=str).encode()).hexdigest()
    return MetaDataset(
        source=LocalArtifactDatasetSource(str(Path(pairs).resolve())),
        name=Path(pairs).name,
        digest=digest[:16],
    )


def log_pairs_input(client: Any, run_id: str, pairs: Path, context: str = "training") -> None:
    """`log_input` of the pair cache on a run of `client` (Lightning's MLFlowLogger has no
    fluent run, so this goes through MlflowClient.log_inputs)."""
    from mlflow.entities import DatasetInput, InputTag

    entity = pairs_dataset(pairs)._to_mlflow_entity()
    client.log_inputs(
        run_id, datasets=[DatasetInput(entity, tags=[InputTag("mlflow.data.context", context)])]
    )


def system_metrics(run_id: str, uri: str) -> Any:
    """MLflow's CPU/memory/disk monitor for `run_id` (start() / finish()); Lightning's logger
    creates runs through the client, where `log_system_metrics=True` does not reach."""
    from mlflow.system_metrics.system_metrics_monitor import SystemMetricsMonitor

    return SystemMetricsMonitor(run_id, sampling_interval=10, tracking_uri=uri)


# How to load a policy logged by `corract train run` (also set as the run's `corract.load` tag).
LOAD_POLICY = (
    "from corract.policies import load_policy; import mlflow; "
    "policy = load_policy(mlflow.artifacts.download_artifacts(run_id=RUN_ID, "
    "artifact_path='{name}'))"
)


def sweep_tags(environ: Any = None) -> dict[str, str]:
    """MLflow tags of a run started inside a sweep point (`corract sweep`, pipeline/flows.py);
    {} outside a sweep. Set them at the run's start: `mlflow.set_tags(tracking.sweep_tags())`.

    The sweep sets, in the environment of each point's `dvc exp run`: CORRACT_SWEEP_ID (the sweep's
    id) and CORRACT_SWEEP_POINT (JSON: {"id", "sweep", "exp", "overrides"}). Tags:
    `corract.sweep_id`, `corract.sweep_point` (the point's key), `corract.sweep_exp` (its DVC
    experiment) and `corract.sweep.<key>` per override (its value as JSON), the names
    `corract.sweep_summary.sweep_summary` groups by.
    """
    import json

    env = os.environ if environ is None else environ
    sweep = env.get("CORRACT_SWEEP_ID")
    if not sweep:
        return {}
    try:
        point = json.loads(env.get("CORRACT_SWEEP_POINT") or "{}")
    except json.JSONDecodeError as err:
        raise ValueError(f"CORRACT_SWEEP_POINT: not JSON ({err})") from None
    tags = {
        "corract.sweep_id": sweep,
        "corract.sweep_point": str(point.get("id", "")),
        "corract.sweep_exp": str(point.get("exp", "")),
    }
    for key, value in (point.get("overrides") or {}).items():
        tags[f"corract.sweep.{key}"] = json.dumps(value)
    return tags
