"""`corract sweep ...`: grids of DVC experiments run by a Prefect flow (pipeline/flows.py).

    corract sweep GRID [--dry-run] [--workers N] [--runner threads|processes|dask|ray]
                       [--address tcp://host:8786]       (= corract sweep run GRID ...)
    corract sweep summary ID [--source auto|manifest|mlflow] [--csv PATH]
    corract sweep serve GRID --cron "0 2 * * *"           (needs PREFECT_API_URL: a server)

GRID is a YAML file or the name of a built-in grid under sweeps/ (smoke, seeds, gap); it is
validated before anything runs (corract/sweep.py). The project is the current directory.
"""

from __future__ import annotations

from pathlib import Path

import typer
from typer.core import TyperGroup

from pipeline.commands import fail


class _RunByDefault(TyperGroup):
    """`corract sweep GRID ...` means `corract sweep run GRID ...`."""

    def parse_args(self, ctx, args):  # type: ignore[override]
        if args and args[0] not in self.commands and args[0] not in ("--help", "-h"):
            args = ["run", *args]
        return super().parse_args(ctx, args)


app = typer.Typer(
    cls=_RunByDefault,
    no_args_is_help=True,
    help="Sweeps: a grid of DVC experiments (Prefect), summaries across seeds.",
)


def _describe(s, statuses, runner) -> None:
    targets = " ".join(s.targets) or "every stage"
    where = f" at {runner.address}" if runner.address else ""
    typer.echo(
        f"sweep {s.sweep_id} ({s.source}): {len(s.points)} point(s), profile {s.profile}, "
        f"targets: {targets}, runner {runner.kind} x{runner.workers}{where}"
    )
    width = max(len(p.exp_name) for p in s.points)
    for p, rev in statuses:
        status = "kept" if rev == "kept" else f"done {rev[:7]}" if rev else "pending"
        overrides = " ".join(a for a in p.set_args(s.profile)[3::2]) or "-"
        typer.echo(f"  {p.index:>3}  {p.exp_name:<{width}}  {status:<12}  {overrides}")


@app.command("run")
def run(
    grid: str = typer.Argument(..., help="a grid file, or a built-in grid's name (sweeps/*.yaml)"),
    dry_run: bool = typer.Option(False, "--dry-run", help="list the points and their status"),
    workers: int = typer.Option(None, min=1, help="points at a time (default: the grid's)"),
    runner: str = typer.Option(None, help="threads, processes, dask or ray (default: the grid's)"),
    address: str = typer.Option(None, help="a Dask scheduler or Ray cluster address"),
) -> None:
    """Run (or with --dry-run list) every point of GRID as a DVC experiment."""
    import dataclasses
    import shlex

    from corract.runner import RunnerSpec
    from corract.sweep import load_grid
    from pipeline import flows

    s = load_grid(grid, ".")
    spec = s.runner
    if runner is not None and runner != spec.kind:  # another kind: the grid's address is not it
        spec = RunnerSpec(kind=runner, workers=spec.workers)
    spec = dataclasses.replace(
        spec,
        workers=workers if workers is not None else spec.workers,
        address=address if address is not None else spec.address,
    )
    _describe(s, flows.point_status(".", s), spec)
    if dry_run:
        cmd = flows.point_command(s.points[0], s.profile, s.targets, dvc=["dvc"])
        typer.echo("point 0 runs: " + shlex.join(cmd))
        return
    try:
        result = flows.run_sweep(s.source, ".", spec)
    except RuntimeError as err:
        fail(err)
    ran = sum(p["status"] == "ran" for p in result["points"])
    typer.echo(
        f"sweep {result['sweep_id']}: {ran} ran, {len(result['points']) - ran} skipped -> "
        f"{result['manifest']}; summary: corract sweep summary {result['sweep_id']}"
    )


@app.command("summary")
def summary(
    sweep_id: str = typer.Argument(..., help="the sweep's id (corract sweep GRID --dry-run)"),
    source: str = typer.Option("auto", help="auto, manifest (results/sweeps/ID.json) or mlflow"),
    over: list[str] = typer.Option(
        [], help="a swept key to aggregate over (repeatable; default: seed and train.seed)"
    ),
    metric: list[str] = typer.Option([], help="only these metrics (repeatable)"),
    csv: Path = typer.Option(None, help="also write the table as CSV"),
) -> None:
    """Mean, std and a 95% interval across seeds per policy, scenario and swept key."""
    import pandas as pd

    from corract.sweep_summary import sweep_summary
    from pipeline import flows

    runs = flows.sweep_runs(".", sweep_id, source)
    table = sweep_summary(runs, over=tuple(over)) if over else sweep_summary(runs)
    if metric:
        table = table[table["metric"].isin(metric)]
    if csv is not None:
        csv.parent.mkdir(parents=True, exist_ok=True)
        table.to_csv(csv, index=False)
    with pd.option_context("display.max_rows", None, "display.width", 160):
        typer.echo(table.to_string(index=False, float_format=lambda x: f"{x:.4g}"))


@app.command("serve")
def serve(
    grid: str = typer.Argument(..., help="a grid file, or a built-in grid's name"),
    cron: str = typer.Option(None, help='a cron schedule, e.g. "0 2 * * *"'),
    name: str = typer.Option(None, help="the deployment's name (default: sweep-<grid name>)"),
) -> None:
    """Serve the sweep as a Prefect deployment (a scheduled or on-demand sweep); blocks."""
    import os

    from corract.sweep import load_grid
    from pipeline import flows
    from pipeline.task_runners import task_runner

    if not os.environ.get("PREFECT_API_URL"):
        raise ValueError(
            "serve needs a Prefect server: start one (`prefect server start --host 127.0.0.1`) and "
            "set PREFECT_API_URL=http://127.0.0.1:4200/api"
        )
    s = load_grid(grid, ".")
    flows.sweep.with_options(task_runner=task_runner(s.runner)).serve(
        name=name or f"sweep-{s.name}",
        parameters={"grid": str(Path(s.source).resolve()), "project": str(Path.cwd())},
        cron=cron,
    )
