"""`corract sim ...` commands: scripted rollouts on the simulated bench, with metrics and videos."""

from __future__ import annotations

import contextlib
import json
import os
import sys
from collections.abc import Iterator
from pathlib import Path

import typer

from pipeline.commands import fail, params_option, profile_option

app = typer.Typer(help="sim commands", no_args_is_help=True)

# Policies `sim rollout` can run today; learned policies arrive with the evaluation issue.
ROLLOUT_POLICIES = ("expert",)


def _check_choices(policy: str, scenario: str) -> None:
    import sim

    if policy not in ROLLOUT_POLICIES:
        fail(
            f"--policy: unknown policy {policy!r}; `sim rollout` runs {list(ROLLOUT_POLICIES)} "
            "(learned policies: `corract eval`)"
        )
    known = sim.registered_scenarios()
    if scenario not in known:
        fail(f"--scenario: unknown scenario {scenario!r}; registered: {sorted(known)}")


@contextlib.contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Send file descriptor 1 to stderr meanwhile: PyBullet's C code prints to stdout when a
    client connects ("argv[0]="), which would corrupt the JSON that `--json` writes there."""
    sys.stdout.flush()
    try:
        fd, err_fd = sys.stdout.fileno(), sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # a captured stream (tests): nothing to guard
        yield
        return
    saved = os.dup(fd)
    try:
        os.dup2(err_fd, fd)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, fd)
        os.close(saved)


@app.command("rollout")
def rollout(
    policy: str = typer.Option("expert", help=f"who acts: {', '.join(ROLLOUT_POLICIES)}"),
    scenario: str = typer.Option(
        "standard", help="a registered scenario (sim.registered_scenarios())"
    ),
    episodes: int = typer.Option(1, min=1, help="number of episodes"),
    seed: int = typer.Option(
        0, min=0, help="seed of the first episode; the next ones use seed+1, ..."
    ),
    cell: int | None = typer.Option(
        None,
        min=0,
        help="grid scenarios (monte_carlo, grayscale): run this cell, else one is drawn per "
        "episode (each row reports its cell)",
    ),
    video: Path | None = typer.Option(None, help="write an mp4 of the three views side by side"),
    video_all: bool = typer.Option(
        False, "--video-all", help="put every episode in the video, not only the first"
    ),
    as_json: bool = typer.Option(False, "--json", help="print one JSON object to stdout"),
    rows: bool = typer.Option(True, "--rows/--no-rows", help="per-episode rows in the JSON"),
    profile: str | None = profile_option(),
    params_file: Path | None = params_option(),
) -> None:
    """Run seeded episodes and report success rates, MASD and RMS jerk (rad/s^2, rad/s^3).

    MASD and jerk are taken over the executed targets at the control rate (`control_hz` in the
    JSON and in every row): the same per-step jitter weighs rate^2 times more.
    """
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    import sim
    from corract.compose import params_from_cli
    from corract.data.record import expert_settings
    from sim.expert import ScriptedExpert
    from sim.rollout import run_rollouts, summarize, write_video

    _check_choices(policy, scenario)
    if video is not None and video.suffix.lower() != ".mp4":
        fail(f"--video: {video}: expected a path ending in .mp4")
    params = params_from_cli(params_file, profile)
    cell_arg = {} if cell is None else {"cell": cell}
    cfg = params.sim
    err = Console(stderr=True)
    seeds = [seed + i for i in range(episodes)]
    record = "none" if video is None else ("all" if video_all else "first")
    expert = expert_settings(params.data)  # the demonstrations' fin rule and brake

    with (
        stdout_to_stderr(),
        Progress(
            TextColumn(f"[bold]{scenario}[/] {policy}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[status]}"),
            TimeElapsedColumn(),
            console=err,
            transient=as_json,
        ) as bar,
    ):
        task = bar.add_task("episodes", total=episodes, status="")
        counts = {"done": 0, "ok": 0}

        def tick(result) -> None:
            counts["done"] += 1
            counts["ok"] += int(result.success)
            bar.update(task, advance=1, status=f"success {counts['ok']}/{counts['done']}")

        results = run_rollouts(
            lambda s: sim.make_env(scenario, seed=s, config=cfg, **cell_arg),
            lambda env, s: ScriptedExpert.from_env(env, seed=s, settings=expert),
            seeds,
            record=record,
            progress=tick,
        )

    summary = {
        "policy": policy,
        "scenario": scenario,
        "profile": params.profile,
        "seed": seed,
        "cell": cell,
        **summarize(results, rows=rows),
    }
    if video is not None:
        frames = [f for r in results for f in r.frames]
        write_video(video, frames, fps=cfg.control_hz)
        summary["video"] = str(video)

    if as_json:
        typer.echo(json.dumps(summary))
        return
    _print_table(summary, Console())


def _print_table(summary: dict, console) -> None:
    from rich.table import Table

    head = Table(
        title=f"{summary['policy']} on {summary['scenario']} ({summary['profile']} profile)"
    )
    for col in ("episodes", "success", "relaxed", "grasped", "steps/s"):
        head.add_column(col, justify="right")
    head.add_row(
        str(summary["episodes"]),
        f"{summary['success_rate']:.1%}",
        f"{summary['relaxed_success_rate']:.1%}",
        f"{summary['grasp_rate']:.1%}",
        f"{summary['steps_per_second']:.1f}",
    )
    console.print(head)
    joints = Table(title=f"mean over episodes (at the control rate, {summary['control_hz']:g} Hz)")
    joints.add_column("metric")
    for j in summary["masd"]:
        joints.add_column(j, justify="right")
    joints.add_row("MASD rad/s^2", *(f"{v:.4f}" for v in summary["masd"].values()))
    joints.add_row("RMS jerk rad/s^3", *(f"{v:.3f}" for v in summary["rms_jerk"].values()))
    console.print(joints)
    if "video" in summary:
        console.print(f"video: {summary['video']}")
