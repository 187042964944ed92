"""`corract data ...` commands: record, ingest, pairs (the DVC stages), and info.

Defaults come from params.yaml (`data:`, `sim:`, `paths:` and `seed`); paths resolve against the
working directory.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import typer

from pipeline.commands import params_option, profile_option

app = typer.Typer(help="data commands", no_args_is_help=True)


def _setup_logging() -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s", force=True)


@app.command("record")
def record_cmd(
    out: Path = typer.Option(
        None, "--out", help="destination folder (default: paths.episodes_dir)"
    ),
    episodes: int = typer.Option(None, "--episodes", help="attempts (default: data.episodes)"),
    seed: int = typer.Option(None, "--seed", help="base seed; episode i uses seed + i"),
    workers: int = typer.Option(None, "--workers", help="processes (default: data.workers)"),
    scenario: str = typer.Option(None, "--scenario", help="default: data.train_scenario"),
    keep_failed: bool = typer.Option(None, "--keep-failed/--drop-failed", help="keep failures"),
    episode_seconds: float = typer.Option(None, "--episode-seconds", help="override (smoke runs)"),
    profile: str = profile_option(),
    params_file: Path = params_option(),
) -> None:
    """Run the scripted expert; one ACT-layout HDF5 file per kept episode (episode_{i:06d}.hdf5,
    i = attempt number, seed + i; dropped failures leave gaps, listed in record_summary.json)."""
    from corract.compose import params_from_cli
    from corract.data.record import expert_settings, record

    _setup_logging()
    p = params_from_cli(params_file, profile)
    summary = record(
        out=out or p.paths.episodes_dir,
        episodes=episodes if episodes is not None else p.data.episodes,
        seed=seed if seed is not None else p.seed,
        scenario=scenario or p.data.train_scenario,
        config=p.sim,
        workers=workers if workers is not None else p.data.workers,
        keep_failed=keep_failed if keep_failed is not None else p.data.keep_failed,
        episode_seconds=episode_seconds,
        noise=p.data.record_noise,
        expert=expert_settings(p.data),
        hold_seconds=p.data.record_hold_seconds,
    )
    typer.echo(
        f"recorded {summary['kept']} of {summary['attempts']} episodes "
        f"({len(summary['dropped'])} failed dropped, {summary['frames']} frames) "
        f"in {summary['seconds']:.1f} s"
    )


@app.command("ingest")
def ingest_cmd(
    sources: list[Path] = typer.Argument(
        ..., help="episode files or folders of *.hdf5, or LeRobotDataset v3 folders"
    ),
    out: Path = typer.Option(..., "--out", help="the Zarr store to write (STORE.zarr)"),
    fps: float = typer.Option(None, "--fps", help="frame rate for files without attrs.fps"),
    fmt: str = typer.Option(
        "auto",
        "--format",
        help="hdf5 (ACT layout), lerobot (LeRobotDataset v3), or auto: lerobot when every "
        "source is a folder with meta/info.json",
    ),
) -> None:
    """Validate episodes (ACT-layout HDF5 or LeRobotDataset v3) and write one Zarr v3 store
    (atomically)."""
    from corract.data.ingest import ingest

    _setup_logging()
    ingest(sources, out, fps=fps, fmt=fmt)
    typer.echo(f"wrote {out}")


@app.command("pairs")
def pairs_cmd(
    store: Path = typer.Option(None, "--store", help="episode store (default: paths.store)"),
    out: Path = typer.Option(None, "--out", help="pair cache to write (default: paths.pairs)"),
    profile: str = profile_option(),
    params_file: Path = params_option(),
) -> None:
    """Build the frame-pair cache (resized frames, pair and chunk indices, normalisation stats)."""
    from corract.compose import params_from_cli
    from corract.data.pairs import build_pairs

    _setup_logging()
    p = params_from_cli(params_file, profile)
    out = out or Path(p.paths.pairs)
    build_pairs(store or p.paths.store, out, p.data)
    typer.echo(f"wrote {out}")


def _du(path: Path) -> tuple[int, int]:
    files = [f for f in path.rglob("*") if f.is_file()]
    return sum(f.stat().st_size for f in files), len(files)


@app.command("info")
def info_cmd(path: Path = typer.Argument(..., help="an episode store or a pair cache")) -> None:
    """Print what a store or pair cache holds (frames, episodes, cameras, size on disk) as JSON."""
    import zarr

    from corract.data.ingest import STORE_FORMAT, open_store
    from corract.data.pairs import open_pairs

    fmt = dict(zarr.open_group(str(path), mode="r").attrs).get("format")
    group = open_store(path) if fmt == STORE_FORMAT else open_pairs(path)
    attrs = dict(group.attrs)
    size, n_files = _du(path)
    keys = ("format", "n_episodes", "n_frames", "cameras", "fps", "state_dim", "action_dim")
    keys += ("source_format",)
    out = {k: attrs.get(k) for k in keys}
    out.update({"bytes_on_disk": size, "files": n_files})
    typer.echo(json.dumps(out, indent=2))
