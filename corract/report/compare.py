"""`corract compare`: a table of MLflow runs (`mlflow.search_runs`), grouped and side by side.

Runs are picked by kind: `eval` (tag kind=eval, one per policy x scenario x profile), `train`
(run names `train-...`), `report` (tag kind=report) or `all`. A `--by` key is looked up as a tag,
then a param (`policy` of a training run is its `policy_name` param); a metric as
`metrics.<name>`. Per group the newest run is shown, with the number of runs the group has (or
every run with `latest=False`).
"""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd

DEFAULT_METRICS = {
    "eval": (
        "success_rate",
        "relaxed_success_rate",
        "mean_masd_all_joints",
        "mean_rms_jerk_all_joints",
        "mean_divergence_ee",
    ),
    "train": ("final/train_loss", "final/val_loss", "final/steps", "final/wall_s"),
    "report": (),
    "all": (),
}
DEFAULT_BY = {"eval": ("policy", "scenario"), "train": ("policy",), "report": ("profile",)}
DEFAULT_BY["all"] = ()
FILTERS = {
    "eval": "tags.kind = 'eval'",
    "train": "attributes.run_name LIKE 'train-%'",
    "report": "tags.kind = 'report'",
    "all": "",
}
ALIASES = {"policy": ("tags.policy", "params.policy_name", "params.policy")}


def _column(df: pd.DataFrame, key: str) -> str:
    for c in (*ALIASES.get(key, ()), f"tags.{key}", f"params.{key}", key):
        if c in df.columns and df[c].notna().any():
            return c
    known = sorted(
        c.split(".", 1)[1]
        for c in df.columns
        if c.startswith(("tags.", "params.")) and "mlflow." not in c
    )
    raise ValueError(f"--by: no tag or param {key!r} in these runs; known: {known}")


def compare_runs(
    uri: str,
    experiment: str = "corract",
    metrics: Sequence[str] | None = None,
    by: Sequence[str] | None = None,
    kind: str = "eval",
    latest: bool = True,
) -> pd.DataFrame:
    """The comparison table (one row per group, or per run with latest=False); `by` and
    `metrics` default per kind (DEFAULT_BY, DEFAULT_METRICS)."""
    import mlflow
    from mlflow import MlflowClient

    from pipeline.tracking import sqlite_path

    if kind not in FILTERS:
        raise ValueError(f"--kind: expected one of {sorted(FILTERS)}, got {kind!r}")
    db = sqlite_path(uri)
    if db is not None and not db.is_file():
        raise FileNotFoundError(f"{db}: no tracking database (tracking URI {uri})")
    if MlflowClient(tracking_uri=uri).get_experiment_by_name(experiment) is None:
        raise ValueError(f"--experiment: no experiment {experiment!r} at {uri}")
    mlflow.set_tracking_uri(uri)
    df = mlflow.search_runs(experiment_names=[experiment], filter_string=FILTERS[kind])
    by = list(DEFAULT_BY[kind] if by is None else by)
    if df.empty:
        return pd.DataFrame(columns=[*by, "runs"])
    names = [m.removeprefix("metrics.") for m in (metrics or DEFAULT_METRICS[kind])]
    absent = [m for m in names if f"metrics.{m}" not in df.columns]
    if absent:
        known = sorted(c.removeprefix("metrics.") for c in df.columns if c.startswith("metrics."))
        raise ValueError(f"--metric: no metric {absent} in these runs; known: {known}")
    keys = {k: _column(df, k) for k in by}
    table = pd.DataFrame({k: df[c] for k, c in keys.items()})
    table["run"] = df["tags.mlflow.runName"] if "tags.mlflow.runName" in df else df["run_id"]
    table["start"] = df["start_time"]
    for m in names:
        table[m] = df[f"metrics.{m}"]
    table = table.sort_values("start", ascending=False)
    if latest and by:
        counts = table.groupby(by, dropna=False).size().rename("runs").reset_index()
        table = table.groupby(by, dropna=False, sort=False).head(1).merge(counts, on=by)
        table = table[[*by, "runs", "run", *names]]
    else:
        table = table[[*by, "run", "start", *names]]
    return table.sort_values(by).reset_index(drop=True) if by else table.reset_index(drop=True)


def format_table(table: pd.DataFrame) -> str:
    if table.empty:
        return "no runs"
    return table.to_string(index=False, float_format=lambda v: f"{v:.4g}", na_rep="-")
