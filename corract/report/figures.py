"""The report's figures (PNG, and SVG where the figure is small), and the data behind its plots.

Each function draws one figure into `out` and returns the files written, or raises `Skip` with
the reason (the data it needs are not there); REPORT.md lists both. Data files for DVC plots go
to `plots` (CSV).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from corract.report import paper
from corract.report.curves import Curves
from corract.report.load import EvalRun, ReportInputError

Runs = dict[tuple[str, str], EvalRun]
COLORS = {"corract": "tab:green", "act": "tab:blue", "dp": "tab:red", "expert": "tab:gray"}
# grid scenarios: (x key, x label, x scale), (y key, y label, y scale)
GRID_AXES = {
    "monte_carlo": (("dq1", "J1 start offset (rad)", 1.0), ("dq2", "J2 start offset (rad)", 1.0)),
    "grayscale": (
        ("speed", "target speed (cm/s)", 100.0),
        ("lateral_offset", "target offset from the arm axis (cm)", 100.0),
    ),
}


class Skip(Exception):
    """A figure that cannot be drawn from the data present; the message says why."""


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _color(policy: str) -> str:
    return COLORS.get(policy, "tab:purple")


def _save(fig: Any, out: Path, name: str, svg: bool = True) -> list[Path]:
    """PNG, and SVG when `svg` (figures of few elements; layouts are the figures' own)."""
    plt = _plt()
    files = [out / f"{name}.png"]
    fig.savefig(files[0], dpi=110)
    if svg:
        files.append(out / f"{name}.svg")
        fig.savefig(files[1])
    plt.close(fig)
    return files


def _dt(run: EvalRun) -> float:
    return 1.0 / float(run.episodes["control_hz"].iloc[0])


def _success_of(run: EvalRun, cell: int, seed: int) -> bool | None:
    e = run.episodes
    hit = e[(e["cell"] == cell) & (e["seed"] == seed)]
    return bool(hit["success"].iloc[0]) if len(hit) else None


# ---------------------------------------------------------------------- radar
def radar(success: pd.DataFrame, out: Path) -> list[Path]:
    """Strict success per main scenario and policy (solid) beside the paper's (dashed)."""
    main = success[success["scenario"].isin(paper.MAIN_SCENARIOS)]
    if main.empty:
        raise Skip("no policy ran any of the five main scenarios")
    plt = _plt()
    axes = list(paper.MAIN_SCENARIOS)
    angles = np.linspace(0, 2 * np.pi, len(axes), endpoint=False).tolist()
    fig, ax = plt.subplots(
        figsize=(8, 6.5), subplot_kw={"projection": "polar"}, layout="constrained"
    )
    for policy in paper.policy_order(set(main["policy"])):
        rows = main[main["policy"] == policy].set_index("scenario")
        ours = [rows["success_pct"].get(s, np.nan) for s in axes]
        ax.plot(angles + angles[:1], ours + ours[:1], "-o", color=_color(policy), label=policy)
        theirs = [paper.paper_success(policy, s) for s in axes]
        label = f"{policy} (paper)"
        if all(t is None for t in theirs):  # DP: the paper gives the relaxed rate only
            theirs = [paper.paper_relaxed(policy, s) for s in axes]
            label = f"{policy} (paper, relaxed)"
        if any(t is not None for t in theirs):
            t = [np.nan if v is None else v for v in theirs]
            ax.plot(
                angles + angles[:1], t + t[:1], "--", color=_color(policy), alpha=0.6, label=label
            )
    ax.set_xticks(angles, [paper.SCENARIO_LABELS[s] for s in axes])
    ax.set_ylim(0, 100)
    ax.set_title("Strict success (%) per scenario")
    fig.legend(loc="outside right upper", fontsize=8)
    return _save(fig, out, "radar")


# ---------------------------------------------------------------------- trajectory clusters
def _cluster_scenario(runs: Runs) -> str:
    for s in (*paper.MAIN_SCENARIOS, *sorted({s for _, s in runs})):
        if any((p, s) in runs and runs[(p, s)].traces for p in ("act", "corract")):
            return s
    raise Skip("neither act nor corract kept traces")


def clusters(runs: Runs, out: Path, plots: Path) -> list[Path]:
    """Predicted chunks (end-effector) of act and corract on one episode, and their divergence."""
    from corract.metrics import tool_points

    scenario = _cluster_scenario(runs)
    have = {p: runs[(p, scenario)] for p in ("act", "corract") if (p, scenario) in runs}
    have = {p: r for p, r in have.items() if r.traces}
    common = set.intersection(*(set(r.traces) for r in have.values()))
    plt = _plt()
    fig = plt.figure(figsize=(11, 8.5), layout="constrained")
    bottom = fig.add_subplot(2, 1, 2)
    for i, policy in enumerate(("act", "corract")):
        ax = fig.add_subplot(2, 2, i + 1, projection="3d")
        ax.set_title(f"{policy} on {scenario}")
        if policy not in have:
            ax.text2D(0.2, 0.5, "no traces", transform=ax.transAxes)
            continue
        run = have[policy]
        cell, seed = min(common) if common else min(run.traces)
        tr = run.trace(cell, seed)
        chunks = tr["chunks"]
        if chunks.size == 0:
            ax.text2D(0.05, 0.5, "chunks of unequal length: not kept", transform=ax.transAxes)
            continue
        n, k = chunks.shape[:2]
        ee = tool_points(chunks.reshape(n * k, -1)).reshape(n, k, 3)
        for c in ee:
            ax.plot(c[:, 0], c[:, 1], c[:, 2], color=_color(policy), alpha=0.25, lw=0.6)
        path = tool_points(tr["targets"])
        ax.plot(path[:, 0], path[:, 1], path[:, 2], color="k", lw=1.5, label="executed")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.set_title(f"{policy} on {scenario}, seed {seed}: {n} chunks of {k}")
        div = tr["divergence_ee_per_step"].astype(float)
        t = np.arange(len(div)) * _dt(run)
        mean = float(np.nanmean(div)) if np.isfinite(div).any() else float("nan")
        bottom.plot(
            t, 1000 * div, color=_color(policy), label=f"{policy}: mean {1000 * mean:.2f} mm"
        )
        ok = np.isfinite(div)
        pd.DataFrame({"t_s": t[ok], "divergence_ee_mm": 1000 * div[ok]}).to_csv(
            plots / f"divergence_{policy}.csv", index=False
        )
    bottom.set_xlabel("time (s)")
    bottom.set_ylabel("cluster divergence (mm)")
    bottom.set_title("Mean distance of the predicted points from the mean trajectory")
    bottom.legend()
    return _save(fig, out, "clusters", svg=False)


# ---------------------------------------------------------------------- torque at closure
def _closure_trace(run: EvalRun) -> tuple[tuple[int, int], dict, bool | None] | None:
    best = None
    for key in sorted(run.traces):
        tr = run.trace(*key)
        if "closure_effort" not in tr or len(tr["closure_effort"]) == 0:
            continue
        ok = _success_of(run, *key)
        if ok:
            return key, tr, ok
        best = best or (key, tr, ok)
    return best


def torque(runs: Runs, out: Path) -> list[Path]:
    """Joint efforts around the gripper's closure (t = 0), one panel per policy."""
    found = []
    for policy in paper.policy_order({p for p, _ in runs}):
        for s in paper.scenario_order({s for p, s in runs if p == policy}):
            hit = _closure_trace(runs[(policy, s)])
            if hit is not None:
                found.append((policy, s, *hit))
                break
    if not found:
        raise Skip("no kept trace reaches a grasp (no closure efforts)")
    plt = _plt()
    fig, axes = plt.subplots(
        len(found), 1, figsize=(8, 3.2 * len(found)), squeeze=False, layout="constrained"
    )
    for ax, (policy, s, (cell, seed), tr, ok) in zip(axes[:, 0], found, strict=True):
        t, eff = tr["closure_t"], tr["closure_effort"]
        for j in range(min(6, eff.shape[1])):
            ax.plot(t, eff[:, j], label=f"J{j + 1}")
        if eff.shape[1] > 6:
            tw = ax.twinx()
            tw.plot(t, eff[:, 6], ":", color="k", label="gripper")
            tw.set_ylabel("gripper effort (N)")
        ax.axvline(0.0, color="gray", ls="--")
        where = f"cell {cell}, " if cell >= 0 else ""
        result = {True: "success", False: "no success", None: "?"}[ok]
        ax.set_title(f"{policy} on {s} ({where}seed {seed}, {result})")
        ax.set_xlabel("time from the gripper's closure (s)")
        ax.set_ylabel("joint effort (N m)")
        ax.legend(fontsize=7, ncol=6)
    return _save(fig, out, "torque_closure")


# ---------------------------------------------------------------------- grid maps
def grid_cells(runs: Runs, scenario: str) -> pd.DataFrame:
    """Per policy and cell of a grid scenario: its coordinates, episodes and success rate."""
    import sim

    if scenario not in sim.registered_scenarios():
        raise Skip(f"scenario {scenario!r} is not registered here")
    cells = sim.SCENARIOS[scenario]().cells()
    rows = []
    for policy in paper.policy_order({p for p, s in runs if s == scenario}):
        run = runs[(policy, scenario)]
        for cell, g in run.episodes.groupby("cell"):
            if not 0 <= int(cell) < len(cells):
                raise ReportInputError(
                    f"{run.path / 'episodes.parquet'}: column 'cell': {cell} is not one of "
                    f"{scenario}'s {len(cells)} cells"
                )
            rows.append(
                {
                    "scenario": scenario,
                    "policy": policy,
                    "cell": int(cell),
                    **cells[int(cell)],
                    "episodes": len(g),
                    "success_rate": float(g["success"].mean()),
                }
            )
    if not rows:
        raise Skip(f"no policy ran {scenario}")
    return pd.DataFrame(rows)


def grid_map(
    table: pd.DataFrame, scenario: str, out: Path, policies: list[str] | None
) -> list[Path]:
    """Success rate over the grid, one heat map per policy."""
    (xk, xl, xs), (yk, yl, ys) = GRID_AXES[scenario]
    present = list(dict.fromkeys(table["policy"]))
    policies = [p for p in (policies or present) if p in present]
    if not policies:
        raise Skip(f"none of the policies {policies} ran {scenario}")
    plt = _plt()
    xv, yv = sorted(table[xk].unique()), sorted(table[yk].unique())
    fig, axes = plt.subplots(
        1, len(policies), figsize=(4.2 * len(policies) + 1, 4), squeeze=False, layout="constrained"
    )
    im = None
    for ax, policy in zip(axes[0], policies, strict=True):
        rows = table[table["policy"] == policy]
        grid = np.full((len(yv), len(xv)), np.nan)
        for r in rows.itertuples():
            grid[yv.index(getattr(r, yk)), xv.index(getattr(r, xk))] = r.success_rate
        im = ax.imshow(grid, origin="lower", cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
        for (i, j), v in np.ndenumerate(grid):
            if math.isfinite(v):
                ax.text(j, i, f"{100 * v:.0f}", ha="center", va="center", fontsize=8)
        ax.set_xticks(range(len(xv)), [f"{xs * v:g}" for v in xv])
        ax.set_yticks(range(len(yv)), [f"{ys * v:g}" for v in yv])
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        n = int(rows["episodes"].sum())
        ax.set_title(f"{policy}: {100 * rows['success_rate'].mean():.0f}% over {n} episodes")
    fig.colorbar(im, ax=axes[0].tolist(), label="strict success rate")
    fig.suptitle(f"{paper.SCENARIO_LABELS.get(scenario, scenario)}: success per cell (%)")
    return _save(fig, out, f"{scenario}_map")


# ---------------------------------------------------------------------- reaction torque
def reaction(runs: Runs, wheel_torque: float, out: Path) -> list[Path]:
    """Reaction torque on the satellite (J1, J2) against the wheels' limit: one episode's time
    series per policy (top), and every episode's peak over the main scenarios (bottom)."""
    policies = paper.policy_order({p for p, _ in runs})
    series = {}
    for policy in policies:
        for s in paper.scenario_order({s for p, s in runs if p == policy}):
            run = runs[(policy, s)]
            if run.traces:
                key = min(run.traces)
                series[policy] = (s, key, run.trace(*key)["reaction_torque"], _dt(run))
                break
    peaks: dict[str, list[np.ndarray]] = {}
    for policy in policies:
        cols = [
            np.concatenate(
                [
                    runs[(policy, s)].episodes[f"peak_torque_{j}"].to_numpy(float)
                    for s in paper.MAIN_SCENARIOS
                    if (policy, s) in runs and f"peak_torque_{j}" in runs[(policy, s)].episodes
                ]
                or [np.zeros(0)]
            )
            for j in ("j1", "j2")
        ]
        if all(len(c) for c in cols):
            peaks[policy] = cols
    if not series and not peaks:
        raise Skip("no reaction-torque traces and no peak_torque columns")
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), layout="constrained")
    for k, joint in enumerate(("J1", "J2")):
        ax = axes[0, k]
        for policy, (s, (_, seed), tau, dt) in series.items():
            t = np.arange(len(tau)) * dt
            ax.plot(
                t, tau[:, k], color=_color(policy), lw=0.8, label=f"{policy} ({s}, seed {seed})"
            )
        for sign in (1, -1):
            ax.axhline(sign * wheel_torque, color="k", ls="--", lw=1)
        ax.set_title(f"{joint} reaction torque, one episode (wheel limit +-{wheel_torque:g} N m)")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("N m")
        ax.legend(fontsize=7)
        ax = axes[1, k]
        if peaks:
            names = list(peaks)
            ax.boxplot([peaks[p][k] for p in names], tick_labels=names)
            ax.axhline(wheel_torque, color="k", ls="--", lw=1, label="wheel limit")
            ax.set_yscale("log")
            ax.legend(fontsize=7)
        ax.set_title(f"{joint} peak |reaction torque| per episode (main scenarios)")
        ax.set_ylabel("N m")
    return _save(fig, out, "reaction_torque", svg=False)  # every step of an episode


# ---------------------------------------------------------------------- learning curves
def learning(curves: Curves, out: Path, plots: Path) -> list[Path]:
    """Training loss, validation loss and eval/success against the step, per policy."""
    if curves.empty:
        raise Skip(f"no training runs found ({curves.source}) and no models/<policy>.json")
    learn = plots / "learning"
    learn.mkdir(parents=True, exist_ok=True)
    plt = _plt()
    fig, (ax_loss, ax_eval) = plt.subplots(1, 2, figsize=(12, 4.2), layout="constrained")
    any_eval = False
    for policy, metrics in curves.series.items():
        c = _color(policy)
        for name, (steps, values) in metrics.items():
            pd.DataFrame({"step": steps.astype(int), name: values}).to_csv(
                learn / f"{name}_{policy}.csv", index=False
            )
        if "train_loss" in metrics:
            ax_loss.plot(
                *metrics["train_loss"], color=c, alpha=0.4, lw=0.7, label=f"{policy} train"
            )
        if "val_loss" in metrics:
            ax_loss.plot(*metrics["val_loss"], "o-", color=c, label=f"{policy} val")
        if "eval_success" in metrics:
            any_eval = True
            ax_eval.plot(*metrics["eval_success"], "o-", color=c, label=policy)
    if not curves.series:  # final values only
        names = list(curves.finals)
        x = np.arange(len(names))
        for off, key in ((-0.2, "train_loss"), (0.2, "val_loss")):
            vals = [curves.finals[p].get(key, np.nan) for p in names]
            ax_loss.bar(x + off, vals, width=0.4, label=key)
        ax_loss.set_xticks(x, names)
        ax_loss.set_title("final losses (models/<policy>.json; no MLflow history)")
    else:
        ax_loss.set_xlabel("optimizer step")
        ax_loss.set_yscale("log")
        ax_loss.set_title("loss (each policy's own objective)")
    ax_loss.legend(fontsize=7)
    if any_eval:
        ax_eval.set_ylim(-0.05, 1.05)
        ax_eval.set_xlabel("optimizer step")
        ax_eval.legend(fontsize=7)
    else:
        ax_eval.text(
            0.1,
            0.5,
            "no eval/success logged\n(train.eval_every_epochs = 0?)",
            transform=ax_eval.transAxes,
        )
    ax_eval.set_title("closed-loop success during training (eval/success)")
    return _save(fig, out, "learning_curves", svg=False)  # every logged step
