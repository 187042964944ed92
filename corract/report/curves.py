"""Learning curves of the training runs: MLflow's metric histories, else models/<policy>.json.

MLflow (the `train-<policy>-<profile>-s<seed>` runs of experiment "corract"): the step losses
(`train/loss_step`), the validation loss (`val/loss`) and, when training evaluated closed-loop
(`train.eval_every_epochs`), `eval/success`, each against the optimizer step. The run that made
models/<policy>.ckpt (its `mlflow_run_id`) is the one shown; without that id (a policy file
trained untracked or elsewhere), the newest run of the policy for the profile, a finished one
before an unfinished one. A store holds many runs of one policy once a user trains variants, so
"newest" alone would plot a variant against the pipeline's model. Without a tracking store (or
runs), models/<policy>.json gives the final values only.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from corract.report.paper import policy_order

# MLflow metric -> the name in plot files and figures
SERIES = {"train/loss_step": "train_loss", "val/loss": "val_loss", "eval/success": "eval_success"}


@dataclass
class Curves:
    source: str
    series: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = field(default_factory=dict)
    finals: dict[str, dict[str, Any]] = field(default_factory=dict)  # models/<policy>.json
    runs: dict[str, str] = field(default_factory=dict)  # policy -> "run name (id, status)"

    @property
    def empty(self) -> bool:
        return not self.series and not self.finals


def shown_uri(uri: str) -> str:
    """`uri` as the report prints it: a SQLite store under the working directory by its
    relative path, so a committed report names no one's home directory."""
    from pipeline.tracking import sqlite_path

    db = sqlite_path(uri)
    if db is None or not db.is_absolute() or not db.is_relative_to(Path.cwd()):
        return uri
    return f"sqlite:///{db.relative_to(Path.cwd())}"


def _store_exists(uri: str) -> bool:
    from pipeline.tracking import sqlite_path

    db = sqlite_path(uri)
    return db is None or db.is_file()  # a server: ask it


def from_mlflow(
    uri: str,
    profile: str | None,
    experiment: str = "corract",
    run_ids: dict[str, str] | None = None,
) -> Curves:
    """Each policy's training run and its metric histories: `run_ids[policy]` where given and
    in the store, else the newest run of the policy (for `profile`, if given)."""
    import mlflow
    from mlflow import MlflowClient

    curves = Curves(f"MLflow {shown_uri(uri)}, experiment {experiment}")
    if not _store_exists(uri):
        curves.source += " (no tracking database)"
        return curves
    client = MlflowClient(tracking_uri=uri)
    if client.get_experiment_by_name(experiment) is None:
        curves.source += " (no such experiment)"
        return curves
    mlflow.set_tracking_uri(uri)
    df = mlflow.search_runs(
        experiment_names=[experiment], filter_string="attributes.run_name LIKE 'train-%'"
    )
    if df.empty or "params.policy_name" not in df:
        return curves
    run_ids = run_ids or {}
    made = df[df["run_id"].isin(set(run_ids.values()))]  # whatever their profile
    if profile and "params.profile" in df:
        df = df[df["params.profile"] == profile]
    df = df.assign(_finished=df["status"] == "FINISHED")
    df = df.sort_values(["_finished", "start_time"], ascending=False)
    for policy in policy_order(
        set(df["params.policy_name"].dropna()) | set(made["params.policy_name"])
    ):
        own = made[made["run_id"] == run_ids.get(policy)]
        row = own.iloc[0] if len(own) else df[df["params.policy_name"] == policy].iloc[0]
        curves.runs[policy] = f"{row['tags.mlflow.runName']} ({row['run_id']}, {row['status']})"
        for key, name in SERIES.items():
            hist = client.get_metric_history(row["run_id"], key)
            if hist:
                # A resumed training logs on to its run and re-logs the steps between its
                # checkpoint and the kill: per step, the value logged last stands.
                latest = {m.step: m.value for m in sorted(hist, key=lambda m: m.timestamp)}
                pts = sorted(latest.items())
                steps, values = (np.array(v, float) for v in zip(*pts, strict=True))
                curves.series.setdefault(policy, {})[name] = (steps, values)
    return curves


def from_models(models_dir: Path) -> dict[str, dict[str, Any]]:
    """models/<policy>.json of every policy trained (final losses, steps, wall time)."""
    out = {}
    if not models_dir.is_dir():
        return out
    for p in sorted(models_dir.glob("*.json")):
        try:
            data = json.loads(p.read_text())
        except json.JSONDecodeError:
            continue  # not a training summary
        if isinstance(data, dict) and "policy" in data:
            out[str(data["policy"])] = {**data, "file": str(p)}
    return out


def run_ids_of(models_dir: Path) -> dict[str, str]:
    """policy -> the MLflow run id stored in models/<policy>.ckpt (where it has one)."""
    from corract.policies.io import training_run_id

    ids = {}
    for ckpt in sorted(models_dir.glob("*.ckpt")) if models_dir.is_dir() else []:
        try:
            run_id = training_run_id(ckpt)
        except ValueError:
            continue  # not a torch file: its curves fall back to the newest run
        if run_id:
            ids[ckpt.stem] = run_id
    return ids


def load_curves(uri: str | None, profile: str | None, models_dir: Path) -> Curves:
    curves = (
        from_mlflow(uri, profile, run_ids=run_ids_of(models_dir))
        if uri
        else Curves("no tracking URI (--no-mlflow)")
    )
    curves.finals = from_models(models_dir)
    if curves.finals:
        curves.source += f"; final values from {models_dir}/<policy>.json"
    return curves
