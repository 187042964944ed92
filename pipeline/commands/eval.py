"""`corract eval`: closed-loop evaluation of a policy on a scenario (`corract.evaluate`).

Writes, atomically (a half-written folder is never left behind), into `--out DIR`:
- `episodes.parquet`: one row per episode (`corract.evaluate.episode_row`);
- `metrics.json`: rates with 95% Wilson intervals and means (DVC metrics);
- `traces/[cell<c>_]seed<s>.npz` for the first episodes: executed targets, observed qpos and
  efforts, every predicted chunk, reaction torques, efforts around the gripper's closure;
- `videos/[cell<c>_]seed<s>.mp4` for the first episodes (the three views side by side);
and logs one MLflow run (`eval-<policy>-<scenario>-<profile>`) with params, metrics and those
files. Paths resolve against the current working directory.

Latency: `--latency-ms`, else `eval.latency_ms.<policy>` in params, else the bench stage's
measurement (`<bench_dir>/latency_<profile>.json`: `median_ms` of act / corract, `chunk_ms` of
DP); the expert has none. Which one was used is recorded in every row.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import typer

from pipeline.commands import params_option, profile_option


def spread_cells(n: int, at_most: int | None) -> tuple[int, ...]:
    """`at_most` of a grid's `n` cells, evenly spread from the first to the last (all: None).

    >>> spread_cells(25, 3)
    (0, 12, 24)
    """
    if at_most is None or at_most >= n:
        return tuple(range(n))
    if at_most == 1:
        return (0,)
    return tuple(round(i * (n - 1) / (at_most - 1)) for i in range(at_most))


def latency_for(policy: str, params: Any, override: float | None) -> tuple[float, str]:
    """The latency (ms) a policy runs with, and where it came from."""
    if policy == "expert":
        return 0.0, "expert (scripted, no inference)"
    if override is not None:
        return float(override), "--latency-ms"
    configured = params.eval.latency_ms.get(policy)
    if configured is not None:
        return float(configured), f"params eval.latency_ms.{policy}"
    path = Path(params.paths.bench_dir) / f"latency_{params.profile}.json"
    if not path.is_file():
        raise FileNotFoundError(
            f"{path}: no latency measurement for policy {policy!r}; run the bench stage "
            f"(`dvc repro bench`), or pass --latency-ms, or set eval.latency_ms.{policy}"
        )
    data = json.loads(path.read_text())
    entry = data.get("policies", {}).get(policy)
    if entry is None:
        raise ValueError(f"{path}: policies.{policy}: missing; the bench did not time it")
    key = "chunk_ms" if entry.get("chunk_ms") is not None else "median_ms"
    return float(entry[key]), f"{path}: policies.{policy}.{key}"


def run_eval(
    policy: str,
    checkpoint: Path | None,
    scenario: str,
    cell: int | None,
    episodes: int | None,
    seed: int | None,
    workers: int,
    latency_ms: float | None,
    out: Path,
    params: Any,
    track: bool = True,
    progress: bool = True,
    runner: str = "local",
    address: str | None = None,
) -> dict[str, Any]:
    """Everything `corract eval` does; returns the metrics. Validates before writing anything.

    `runner` "local" runs the episodes in this machine's worker processes; "processes", "dask"
    or "ray" (with `address`: a cluster's scheduler) runs them as Prefect tasks
    (`pipeline.evaluate_flow.evaluate_with_prefect`), the same rows either way.
    """
    import sim
    from corract.data.atomic import atomic_dir
    from corract.data.record import expert_settings
    from corract.evaluate import EvalSpec, check_compatible, summarize
    from corract.policies.registry import registered_policies

    known = sim.registered_scenarios()
    if scenario not in known:
        raise ValueError(f"--scenario: unknown scenario {scenario!r}; registered: {known}")
    if policy != "expert" and policy not in registered_policies():
        raise ValueError(
            f"--policy: unknown policy {policy!r}; known: expert, {registered_policies()}"
        )
    # the grid's cells from the scenario itself (building an env would start a PyBullet world)
    grid = sim.SCENARIOS[scenario]().cells()
    if cell is not None and not grid:
        raise ValueError(f"--cell: scenario {scenario!r} has no grid cells")
    if cell is not None and not 0 <= cell < len(grid):
        raise ValueError(f"--cell: scenario {scenario!r} has cells 0..{len(grid) - 1}")
    cells: tuple[int | None, ...] = (
        (cell,)
        if cell is not None
        else spread_cells(len(grid), params.eval.max_cells)
        if grid
        else (None,)
    )
    if policy != "expert":
        checkpoint = checkpoint or Path(params.paths.models_dir) / f"{policy}.ckpt"
        if not checkpoint.is_file():
            raise FileNotFoundError(
                f"{checkpoint}: no policy checkpoint; train it (`corract train run --policy "
                f"{policy}`) or pass --checkpoint"
            )
    latency, latency_source = latency_for(policy, params, latency_ms)
    n = episodes or (params.eval.grid_episodes if grid else params.eval.episodes)
    first = params.eval.seed_offset if seed is None else seed
    spec = EvalSpec(
        policy=policy,
        checkpoint=str(checkpoint) if checkpoint else None,
        scenario=scenario,
        cells=cells,
        seeds=tuple(first + i for i in range(n)),
        sim=params.sim,
        gap=params.data.pair_gap,
        latency_ms=latency,
        spacecraft=params.spacecraft,
        keep_traces=params.eval.keep_traces,
        record=params.eval.videos,
        inference=params.inference,
        # the demonstrations' fin rule, so the expert's row is the demonstrator's own success
        expert=expert_settings(params.data) if policy == "expert" else None,
    )
    train_run = None
    if policy != "expert":  # fail here, before any worker starts or anything is written
        from corract.policies.io import load_policy, training_run_id

        check_compatible(load_policy(checkpoint), spec)
        train_run = training_run_id(checkpoint)

    runner_spec = None
    if runner != "local":
        from corract.runner import RunnerSpec

        runner_spec = RunnerSpec(kind=runner, workers=workers, address=address)  # checks it
    elif address is not None:
        raise ValueError("--address: only with --runner dask or ray")
    if runner_spec is None:
        results = _run_with_progress(spec, workers, progress)
    else:
        from pipeline.evaluate_flow import evaluate_with_prefect

        results = evaluate_with_prefect(spec, runner_spec)
    rows = [r["row"] for r in results]
    for r in rows:
        r["latency_source"] = latency_source
    metrics = {
        "policy": policy,
        "scenario": scenario,
        "profile": params.profile,
        "latency_source": latency_source,
        "workers": workers,
        # how chunks were executed (params' inference; DP runs its own queue)
        "execution": {
            "temporal_agg": rows[0]["temporal_agg"],
            "agg_k": rows[0]["agg_k"] if rows[0]["temporal_agg"] else None,
            "agg_convention": params.inference.agg_convention,
            "n_action_steps": rows[0]["n_action_steps"],
        },
        **summarize(rows),
    }
    with atomic_dir(out) as tmp:
        _write_outputs(tmp, spec, results, rows, metrics)
    if track:
        _track(params, spec, metrics, out, train_run)
    return metrics


def _run_with_progress(spec: Any, workers: int, progress: bool) -> list[dict[str, Any]]:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from corract.evaluate import evaluate

    total = len(spec.episodes())
    with Progress(
        TextColumn(f"[bold]{spec.scenario}[/] {spec.policy}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[status]}"),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        disable=not progress,
    ) as bar:
        task = bar.add_task("episodes", total=total, status="")
        done = {"n": 0, "ok": 0}

        def tick(result: dict[str, Any]) -> None:
            done["n"] += 1
            done["ok"] += int(result["row"]["success"])
            bar.update(task, advance=1, status=f"success {done['ok']}/{done['n']}")

        return evaluate(spec, workers=workers, progress=tick)


def _write_outputs(tmp: Path, spec: Any, results: list, rows: list, metrics: dict) -> None:
    import numpy as np
    import pandas as pd

    from sim.rollout import write_video

    pd.DataFrame(rows).to_parquet(tmp / "episodes.parquet", index=False)
    for sub in ("traces", "videos"):  # always there (DVC outputs), empty if none are kept
        (tmp / sub).mkdir()
    (tmp / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    for r in results:
        cell = r["row"]["cell"]
        name = (f"cell{cell}_" if cell >= 0 else "") + f"seed{r['row']['seed']}"
        if r["trace"] is not None:
            np.savez_compressed(tmp / "traces" / f"{name}.npz", **r["trace"])
        if r["frames"]:
            write_video(tmp / "videos" / f"{name}.mp4", r["frames"], fps=spec.sim.control_hz)


def _track(params: Any, spec: Any, metrics: dict, out: Path, train_run: str | None) -> None:
    import mlflow

    from pipeline import tracking

    uri = tracking.tracking_uri(params)
    tracking.ensure_experiment(uri)
    mlflow.set_tracking_uri(uri)
    mlflow.set_experiment(tracking.EXPERIMENT)
    name = f"eval-{spec.policy}-{spec.scenario}-{params.profile}"
    with mlflow.start_run(run_name=name):
        mlflow.set_tags(
            {
                **tracking.run_tags(params, "eval", spec.policy),
                "corract.scenario": spec.scenario,
                "kind": "eval",
                "policy": spec.policy,
                "scenario": spec.scenario,
                "profile": params.profile,
                "git_commit": tracking.git_commit() or "unknown",
                **({"training_run_id": train_run} if train_run else {}),
            }
        )
        mlflow.log_params(
            {
                "policy": spec.policy,
                "checkpoint": spec.checkpoint or "",
                "scenario": spec.scenario,
                "cells": len(spec.cells),
                "episodes_per_cell": len(spec.seeds),
                "first_seed": spec.seeds[0],
                "latency_ms": spec.latency_ms,
                "latency_source": metrics["latency_source"],
                "control_hz": spec.sim.control_hz,
                **{f"execution.{k}": v for k, v in metrics["execution"].items()},
            }
        )
        mlflow.log_metrics(
            {
                k: float(v)
                for k, v in metrics.items()
                if isinstance(v, int | float) and not isinstance(v, bool)
            }
        )
        mlflow.log_artifacts(str(out))


def register(app: typer.Typer) -> None:
    """Add `corract eval` to the top-level app."""

    @app.command("eval")
    def eval_command(
        policy: str = typer.Option(..., help="act, corract, dp, or expert"),
        checkpoint: Path = typer.Option(None, help="policy file (default models/<policy>.ckpt)"),
        scenario: str = typer.Option("standard", help="a registered scenario"),
        cell: int = typer.Option(None, min=0, help="one cell of a grid scenario (default: all)"),
        episodes: int = typer.Option(None, min=1, help="episodes (per cell); default: params"),
        seed: int = typer.Option(None, min=0, help="first seed (default: eval.seed_offset)"),
        workers: int = typer.Option(None, min=1, help="worker processes (default eval.workers)"),
        latency_ms: float = typer.Option(None, min=0.0, help="inference latency to model (ms)"),
        out: Path = typer.Option(..., help="output folder"),
        profile: str = profile_option(),
        params_file: Path = params_option(),
        track: bool = typer.Option(True, help="log an MLflow run"),
        runner: str = typer.Option(
            "local",
            help="local (this machine's worker processes), or processes, dask or ray: the "
            "episodes as Prefect tasks",
        ),
        address: str = typer.Option(None, help="a Dask scheduler or Ray cluster (with --runner)"),
    ) -> None:
        """Run closed-loop episodes of a policy and write rows, metrics, traces and videos."""
        from corract.compose import params_from_cli

        params = params_from_cli(params_file, profile)
        m = run_eval(
            policy,
            checkpoint,
            scenario,
            cell,
            episodes,
            seed,
            workers or params.eval.workers,
            latency_ms,
            out,
            params,
            track,
            runner=runner,
            address=address,
        )
        lo, hi = m["success_ci95"]
        typer.echo(
            f"{policy} on {scenario}: success {m['success_rate']:.1%} [{lo:.1%}, {hi:.1%}] over "
            f"{m['episodes']} episodes, relaxed {m['relaxed_success_rate']:.1%}, MASD j1 "
            f"{m['mean_masd_j1']:.3g} j2 {m['mean_masd_j2']:.3g} rad/s^2, latency "
            f"{m['latency_ms']:.0f} ms ({m['latency_steps']} steps) -> {out}"
        )
