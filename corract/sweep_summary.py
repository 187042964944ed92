"""Sweep summaries: MLflow runs of a sweep -> mean, std and a 95% t interval across seeds.

`sweep_summary(runs_df)` groups the runs (one row per run, `mlflow.search_runs` columns) by
policy, scenario and every swept key but the seed; `runs_frame(manifest)` builds that frame from a
sweep's manifest when MLflow is not at hand. The grid itself is corract/sweep.py.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

from corract.sweep import CHOOSERS, SEED_KEYS, TAG_KEY_PREFIX, TAG_POINT, TAG_SWEEP

# t quantiles (0.975) for 1..30 degrees of freedom; above, a Cornish-Fisher expansion
_T975 = (
    12.7062, 4.3027, 3.1824, 2.7764, 2.5706, 2.4469, 2.3646, 2.3060, 2.2622, 2.2281,
    2.2010, 2.1788, 2.1604, 2.1448, 2.1314, 2.1199, 2.1098, 2.1009, 2.0930, 2.0860,
    2.0796, 2.0739, 2.0687, 2.0639, 2.0595, 2.0555, 2.0518, 2.0484, 2.0452, 2.0423,
)  # fmt: skip


def t975(df: int) -> float:
    """The 0.975 quantile of Student's t with `df` degrees of freedom (NaN for df < 1)."""
    if df < 1:
        return math.nan
    if df <= len(_T975):
        return _T975[df - 1]
    z = 1.959964
    return z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)


def _column(df: Any, name: str) -> str | None:
    for c in (name, f"tags.{name}", f"params.{name}"):
        if c in df.columns:
            return c
    return None


def sweep_summary(runs_df: Any, over: str | tuple[str, ...] = SEED_KEYS) -> Any:
    """Mean, std and a 95% interval of every metric across `over` (the seed keys), per group.

    `runs_df` has one row per run, in the layout of `mlflow.search_runs`: metrics as
    `metrics.<name>`, the policy and scenario as `policy`/`scenario` (or `tags.`/`params.` of
    those names), each swept key as `tags.corract.sweep.<key>` (a JSON value, as
    `pipeline.tracking.sweep_tags` writes it). Groups: policy, scenario and every swept key that
    varies, but `over` and the choosers (`eval.policies`, `eval.scenarios`: a grid that splits
    its points by policy groups them by the metrics' own `policy` already). Returns one row per
    group and metric: the group's columns (swept keys by their dotted names), `metric`, `n`
    (runs), `mean`, `std` (ddof 1), `ci95_low`, `ci95_high`
    (mean -+ t(0.975, n-1) std / sqrt(n); NaN for a single run).
    """
    import numpy as np
    import pandas as pd

    overs = (over,) if isinstance(over, str) else tuple(over)
    df = pd.DataFrame(runs_df).copy()
    group: list[str] = []
    for name in ("policy", "scenario"):
        col = _column(df, name)
        if col is not None:
            df[name] = df[col].where(df[col].notna(), "")
            group.append(name)
    swept = sorted(c for c in df.columns if c.startswith("tags." + TAG_KEY_PREFIX))
    for col in swept:
        key = col.removeprefix("tags." + TAG_KEY_PREFIX)
        labels = df[col].map(_json_label)
        if key in overs or key in CHOOSERS or labels.nunique(dropna=False) <= 1:
            continue
        df[key] = labels
        group.append(key)
    metrics = [
        c
        for c in df.columns
        if c.startswith("metrics.")
        and pd.api.types.is_numeric_dtype(df[c])
        and not pd.api.types.is_bool_dtype(df[c])
    ]
    columns = [*group, "metric", "n", "mean", "std", "ci95_low", "ci95_high"]
    rows = []
    groups = df.groupby(group, dropna=False, sort=True) if group else [((), df)]
    for values, part in groups:
        values = values if isinstance(values, tuple) else (values,)
        for col in metrics:
            x = part[col].dropna().to_numpy(dtype=float)
            if len(x) == 0:
                continue
            mean = float(np.mean(x))
            std = float(np.std(x, ddof=1)) if len(x) > 1 else math.nan
            half = t975(len(x) - 1) * std / math.sqrt(len(x)) if len(x) > 1 else math.nan
            rows.append(
                [*values, col.removeprefix("metrics."), len(x), mean, std, mean - half, mean + half]
            )
    return pd.DataFrame(rows, columns=columns)


def _json_label(value: Any) -> Any:
    if isinstance(value, str):
        try:
            decoded = json.loads(value)
        except json.JSONDecodeError:
            return value
        return json.dumps(decoded) if isinstance(decoded, list | dict) else decoded
    return value


def runs_frame(manifest: Mapping[str, Any]) -> Any:
    """runs_df (the layout `sweep_summary` reads) from a sweep's manifest (pipeline.flows).

    One row per point and metrics file; the policy and scenario come from the file's own
    `policy`/`scenario` entries (corract's evaluation metrics carry both), else empty.
    """
    import pandas as pd

    rows = []
    for point in manifest.get("points", []):
        for file, data in sorted((point.get("metrics") or {}).items()):
            if not isinstance(data, Mapping):
                continue
            row: dict[str, Any] = {
                f"tags.{TAG_SWEEP}": manifest.get("sweep_id"),
                f"tags.{TAG_POINT}": point.get("key"),
                "tags.dvc_exp": point.get("exp_name"),
                "tags.metrics_file": file,
                "tags.policy": data.get("policy", ""),
                "tags.scenario": data.get("scenario", ""),
            }
            for key, value in (point.get("overrides") or {}).items():
                row[f"tags.{TAG_KEY_PREFIX}{key}"] = json.dumps(value)
            for name, value in _flat_numbers(data).items():
                row[f"metrics.{name}"] = value
            rows.append(row)
    return pd.DataFrame(rows)


def _flat_numbers(data: Mapping[str, Any], prefix: str = "") -> dict[str, float]:
    out: dict[str, float] = {}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flat_numbers(value, f"{name}."))
        elif isinstance(value, int | float) and not isinstance(value, bool):
            out[name] = float(value)
    return out
