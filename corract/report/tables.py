"""The report's tables (success, oscillation), its headline metrics and Markdown rendering.

Success: strict (grasp, stop, MASD of J1/J2 within the limits) and relaxed (grasp and stop) rates
per scenario x policy with 95% Wilson intervals, beside the paper's. Oscillation: MASD (rad/s^2)
and RMS jerk (rad/s^3) per episode, the mean over the six arm joints and J1, J2 alone, averaged
over episodes (95% t intervals), beside the paper's table (which averages over all joints).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from corract.report import paper
from corract.report.load import JOINTS, EvalRun
from corract.report.stats import Rate, mean_interval

Runs = dict[tuple[str, str], EvalRun]


def ordered_keys(runs: Runs) -> list[tuple[str, str]]:
    """(policy, scenario) pairs, scenarios in the paper's order, policies corract, act, dp."""
    scenarios = paper.scenario_order({s for _, s in runs})
    policies = paper.policy_order({p for p, _ in runs})
    return [(p, s) for s in scenarios for p in policies if (p, s) in runs]


def rate(run: EvalRun, column: str = "success") -> Rate:
    return Rate(int(run.episodes[column].sum()), run.n)


def joint_mean(run: EvalRun, metric: str) -> np.ndarray:
    """Per episode: `metric` (masd / rms_jerk) averaged over the six arm joints."""
    return run.episodes[[f"{metric}_{j}" for j in JOINTS]].to_numpy(float).mean(axis=1)


def success_table(runs: Runs) -> pd.DataFrame:
    rows = []
    for policy, scenario in ordered_keys(runs):
        run = runs[(policy, scenario)]
        s, r = rate(run, "success"), rate(run, "relaxed_success")
        rows.append(
            {
                "scenario": scenario,
                "policy": policy,
                "episodes": run.n,
                "success": s.k,
                "success_pct": 100 * s.p,
                "success_lo_pct": 100 * s.ci[0],
                "success_hi_pct": 100 * s.ci[1],
                "paper_success_pct": paper.paper_success(policy, scenario),
                "relaxed": r.k,
                "relaxed_pct": 100 * r.p,
                "relaxed_lo_pct": 100 * r.ci[0],
                "relaxed_hi_pct": 100 * r.ci[1],
                "paper_relaxed_pct": paper.paper_relaxed(policy, scenario),
            }
        )
    return pd.DataFrame(rows, columns=_SUCCESS_COLUMNS)


_SUCCESS_COLUMNS = [
    "scenario",
    "policy",
    "episodes",
    "success",
    "success_pct",
    "success_lo_pct",
    "success_hi_pct",
    "paper_success_pct",
    "relaxed",
    "relaxed_pct",
    "relaxed_lo_pct",
    "relaxed_hi_pct",
    "paper_relaxed_pct",
]


def oscillation_table(runs: Runs) -> pd.DataFrame:
    rows = []
    for policy, scenario in ordered_keys(runs):
        run = runs[(policy, scenario)]
        masd, jerk = (
            mean_interval(joint_mean(run, "masd")),
            mean_interval(joint_mean(run, "rms_jerk")),
        )
        rates = sorted(run.episodes["control_hz"].unique())
        p_masd, p_jerk = paper.paper_oscillation(policy, scenario)
        rows.append(
            {
                "scenario": scenario,
                "policy": policy,
                "episodes": run.n,
                "control_hz": float(rates[0]) if len(rates) == 1 else float("nan"),
                "masd_mean": masd.mean,
                "masd_lo": masd.ci[0],
                "masd_hi": masd.ci[1],
                "masd_j1": float(run.episodes["masd_j1"].mean()),
                "masd_j2": float(run.episodes["masd_j2"].mean()),
                "paper_masd": p_masd,
                "jerk_mean": jerk.mean,
                "jerk_lo": jerk.ci[0],
                "jerk_hi": jerk.ci[1],
                "jerk_j1": float(run.episodes["rms_jerk_j1"].mean()),
                "jerk_j2": float(run.episodes["rms_jerk_j2"].mean()),
                "paper_jerk": p_jerk,
            }
        )
    return pd.DataFrame(rows, columns=_OSC_COLUMNS)


_OSC_COLUMNS = [
    "scenario",
    "policy",
    "episodes",
    "control_hz",
    "masd_mean",
    "masd_lo",
    "masd_hi",
    "masd_j1",
    "masd_j2",
    "paper_masd",
    "jerk_mean",
    "jerk_lo",
    "jerk_hi",
    "jerk_j1",
    "jerk_j2",
    "paper_jerk",
]


def _mean_or_none(run: EvalRun, column: str) -> float | None:
    v = run.column(column)
    if v is None:
        return None
    v = v[np.isfinite(v)]
    return float(v.mean()) if len(v) else None


def headline(runs: Runs) -> dict[str, dict[str, dict[str, Any]]]:
    """{policy: {scenario: {metric: value}}}: the numbers DVC tracks (summary.json)."""
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for policy, scenario in ordered_keys(runs):
        run = runs[(policy, scenario)]
        s, r = rate(run, "success"), rate(run, "relaxed_success")
        entry: dict[str, Any] = {
            "episodes": run.n,
            "success": s.p,
            "success_lo": s.ci[0],
            "success_hi": s.ci[1],
            "relaxed_success": r.p,
            "relaxed_success_lo": r.ci[0],
            "relaxed_success_hi": r.ci[1],
            "masd_mean": float(joint_mean(run, "masd").mean()),
            "masd_j1": float(run.episodes["masd_j1"].mean()),
            "masd_j2": float(run.episodes["masd_j2"].mean()),
            "rms_jerk_mean": float(joint_mean(run, "rms_jerk").mean()),
        }
        for col in ("divergence_ee", "divergence_joint", "peak_torque_j1", "peak_torque_j2"):
            value = _mean_or_none(run, col)
            if value is not None:
                entry[col] = value
        if "wheel_saturated" in run.episodes:
            entry["wheel_saturated"] = float(run.episodes["wheel_saturated"].mean())
        out.setdefault(policy, {})[scenario] = entry
    return out


# ---------------------------------------------------------------------- rendering
def _num(v: Any, fmt: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:{fmt}}"


def md_table(headers: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def success_markdown(table: pd.DataFrame) -> str:
    headers = ["scenario", "policy", "n", "strict % [95% CI]", "paper strict %"]
    headers += ["relaxed % [95% CI]", "paper relaxed %"]
    rows = []
    for r in table.itertuples():
        rows.append(
            [
                r.scenario,
                r.policy,
                str(r.episodes),
                f"{r.success_pct:.1f} [{r.success_lo_pct:.1f}, {r.success_hi_pct:.1f}]",
                _num(r.paper_success_pct, ".1f"),
                f"{r.relaxed_pct:.1f} [{r.relaxed_lo_pct:.1f}, {r.relaxed_hi_pct:.1f}]",
                _num(r.paper_relaxed_pct, ".1f"),
            ]
        )
    return md_table(headers, rows)


def oscillation_markdown(table: pd.DataFrame) -> str:
    headers = ["scenario", "policy", "n", "Hz", "MASD mean [95% CI]", "MASD J1", "MASD J2"]
    headers += ["paper MASD", "jerk mean [95% CI]", "jerk J1", "jerk J2", "paper jerk"]
    rows = []
    for r in table.itertuples():
        masd = _num(r.masd_mean, ".3g")
        jerk = _num(r.jerk_mean, ".3g")
        if math.isfinite(r.masd_lo):
            masd += f" [{r.masd_lo:.3g}, {r.masd_hi:.3g}]"
            jerk += f" [{r.jerk_lo:.3g}, {r.jerk_hi:.3g}]"
        rows.append(
            [
                r.scenario,
                r.policy,
                str(r.episodes),
                _num(r.control_hz, "g"),
                masd,
                _num(r.masd_j1, ".3g"),
                _num(r.masd_j2, ".3g"),
                _num(r.paper_masd, "g"),
                jerk,
                _num(r.jerk_j1, ".3g"),
                _num(r.jerk_j2, ".3g"),
                _num(r.paper_jerk, "g"),
            ]
        )
    return md_table(headers, rows)
