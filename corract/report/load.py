"""Read `corract eval` outputs: every `<eval_dir>/<policy>-<scenario>/` with an episodes.parquet.

Which policy and scenario a folder holds is read from its rows (the folder name is only a
name). Every folder is checked before the report writes anything: a parquet that cannot be read,
lacks a required column, holds no rows, mixes policies or scenarios, or has non-boolean success
columns is a `ReportInputError` naming the file and the column. Hidden folders (an interrupted
eval's `.name.tmp-<pid>`) and folders without episodes.parquet are skipped, with a note.

Traces (`traces/[cell<c>_]seed<s>.npz`, `corract.evaluate.episode_row`'s `extra`) are opened on
demand; a trace missing a key the figures need is a `ReportInputError` too.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

JOINTS = tuple(f"j{i}" for i in range(1, 7))
REQUIRED_COLUMNS = (
    "policy",
    "scenario",
    "cell",
    "seed",
    "success",
    "relaxed_success",
    "control_hz",
    *(f"masd_{j}" for j in JOINTS),
    *(f"rms_jerk_{j}" for j in JOINTS),
)
BOOL_COLUMNS = ("success", "relaxed_success", "grasped", "stopped", "wheel_saturated")
NUMERIC_COLUMNS = (
    "control_hz",
    *(f"masd_{j}" for j in JOINTS),
    *(f"rms_jerk_{j}" for j in JOINTS),
)
TRACE_KEYS = ("targets", "chunk_t", "chunks", "divergence_ee_per_step", "reaction_torque")
_TRACE_NAME = re.compile(r"^(?:cell(\d+)_)?seed(\d+)\.npz$")


class ReportInputError(ValueError):
    """An eval output the report cannot use; the message names the file (and column)."""


@dataclass
class EvalRun:
    """One (policy, scenario) evaluation folder."""

    path: Path
    policy: str
    scenario: str
    episodes: pd.DataFrame
    metrics: dict[str, Any] = field(default_factory=dict)
    traces: dict[tuple[int, int], Path] = field(default_factory=dict)  # (cell, seed) -> npz

    @property
    def n(self) -> int:
        return len(self.episodes)

    def trace(self, cell: int, seed: int) -> dict[str, np.ndarray]:
        """The arrays of one kept trace; every key of TRACE_KEYS must be there."""
        path = self.traces[(cell, seed)]
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except Exception as err:  # a truncated or foreign file
            raise ReportInputError(f"{path}: cannot read trace: {err}") from err
        missing = [k for k in TRACE_KEYS if k not in data]
        if missing:
            raise ReportInputError(f"{path}: trace lacks key(s) {missing}")
        return data

    def column(self, name: str) -> np.ndarray | None:
        """A column as floats, None when the parquet has no such column."""
        if name not in self.episodes:
            return None
        return self.episodes[name].to_numpy(dtype=float)


def _check_columns(path: Path, df: pd.DataFrame) -> None:
    missing = [c for c in REQUIRED_COLUMNS if c not in df.columns]
    if missing:
        raise ReportInputError(
            f"{path}: missing required column(s) {missing} (written by `corract eval`; re-run it)"
        )
    if df.empty:
        raise ReportInputError(f"{path}: no episodes (0 rows)")
    for c in BOOL_COLUMNS:
        if c not in df.columns:
            continue
        col = df[c]
        ok = pd.api.types.is_bool_dtype(col) or (
            pd.api.types.is_integer_dtype(col) and col.isin([0, 1]).all()
        )
        if not ok:
            raise ReportInputError(f"{path}: column {c!r}: expected booleans, got {col.dtype}")
    for c in NUMERIC_COLUMNS:
        if not pd.api.types.is_numeric_dtype(df[c]):
            raise ReportInputError(f"{path}: column {c!r}: expected numbers, got {df[c].dtype}")
    for c in ("policy", "scenario"):
        values = df[c].unique()
        if len(values) != 1:
            raise ReportInputError(f"{path}: column {c!r}: one value expected, got {list(values)}")
        if not isinstance(values[0], str) or not values[0]:
            raise ReportInputError(f"{path}: column {c!r}: expected a name, got {values[0]!r}")


def load_run(folder: Path) -> EvalRun:
    """One eval folder, validated (see the module docstring)."""
    path = folder / "episodes.parquet"
    try:
        df = pd.read_parquet(path)
    except Exception as err:
        raise ReportInputError(f"{path}: cannot read parquet: {err}") from err
    _check_columns(path, df)
    for c in BOOL_COLUMNS:
        if c in df.columns:
            df[c] = df[c].astype(bool)
    metrics: dict[str, Any] = {}
    mpath = folder / "metrics.json"
    if mpath.is_file():
        try:
            metrics = json.loads(mpath.read_text())
        except json.JSONDecodeError as err:
            raise ReportInputError(f"{mpath}: not valid JSON: {err}") from err
        if not isinstance(metrics, dict):
            raise ReportInputError(f"{mpath}: expected a JSON object")
    traces = {}
    tdir = folder / "traces"
    if tdir.is_dir():
        for p in sorted(tdir.iterdir()):
            m = _TRACE_NAME.match(p.name)
            if m:
                traces[(int(m.group(1)) if m.group(1) else -1, int(m.group(2)))] = p
    return EvalRun(
        folder, str(df["policy"].iloc[0]), str(df["scenario"].iloc[0]), df, metrics, traces
    )


def load_eval_dir(eval_dir: str | Path) -> tuple[dict[tuple[str, str], EvalRun], list[str]]:
    """Every eval folder under `eval_dir`: {(policy, scenario): run}, and notes on what was skipped.

    Raises:
        FileNotFoundError: `eval_dir` does not exist.
        ReportInputError: a folder's outputs are unusable, or two folders hold the same pair.
    """
    eval_dir = Path(eval_dir)
    if not eval_dir.is_dir():
        raise FileNotFoundError(f"{eval_dir}: no eval folder (run `corract eval` first)")
    runs: dict[tuple[str, str], EvalRun] = {}
    notes: list[str] = []
    for folder in sorted(p for p in eval_dir.iterdir() if p.is_dir()):
        if folder.name.startswith("."):
            notes.append(f"skipped {folder}: hidden (an interrupted write?)")
            continue
        if not (folder / "episodes.parquet").is_file():
            notes.append(f"skipped {folder}: no episodes.parquet")
            continue
        run = load_run(folder)
        key = (run.policy, run.scenario)
        if key in runs:
            raise ReportInputError(
                f"{folder}: holds {run.policy} on {run.scenario}, as does {runs[key].path}; "
                "keep one (or report on separate --eval-dir folders)"
            )
        if folder.name != f"{run.policy}-{run.scenario}":
            notes.append(f"{folder}: holds {run.policy} on {run.scenario} (by its rows)")
        runs[key] = run
    return runs, notes
