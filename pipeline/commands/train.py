"""`corract train ...` commands.

`corract train run --policy P` trains one policy on the frame-pair cache and writes
`models/<P>.ckpt` (weights-only loadable, `corract.policies.load_policy`) and `models/<P>.json`
(final losses, samples/s, epochs, steps, parameter count, wall time), tracking the run in MLflow
(`pipeline.tracking`). Every default comes from params.yaml; every path resolves against the
working directory. Lightning's
`last.ckpt` goes to `models/<P>.lightning/`; a rerun made with the same configuration resumes
from it, otherwise it trains from scratch and prints why (`corract.train.fit`). A resumed run
logs on to the MLflow run its checkpoint names, so one run holds every step.

Multi-GPU: set `train.accelerator: gpu`, `train.devices: N`, `train.strategy: ddp` in params and
launch under torchrun: `torchrun --nproc_per_node N -m pipeline.cli train run --policy P`.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import typer

from pipeline.commands import fail, params_option, profile_option

app = typer.Typer(help="train commands", no_args_is_help=True)


@app.command("run")
def run(
    policy: str = typer.Option(
        ..., "--policy", help="a registered policy (corract.policies.registry)"
    ),
    profile: str = profile_option(),
    pairs: Path = typer.Option(None, help="frame-pair cache (default: paths.pairs)"),
    out: Path = typer.Option(None, help="checkpoint path (default: <models_dir>/<policy>.ckpt)"),
    epochs: int = typer.Option(None, min=1, help="override train.epochs"),
    max_steps: int = typer.Option(None, min=1, help="stop after this many optimizer steps"),
    params_file: Path = params_option(),
    track: bool = typer.Option(True, help="log the run to MLflow (pipeline.tracking)"),
    progress: bool = typer.Option(True, help="progress bar and model summary"),
) -> None:
    """Train one policy (Lightning), track it in MLflow and write its checkpoint and metrics."""
    from corract.compose import params_from_cli
    from corract.policies.registry import registered_policies
    from corract.schema import ConfigError

    try:
        params = params_from_cli(params_file, profile)
    except ConfigError as err:
        fail(str(err))
    known = registered_policies()
    if policy not in known:
        fail(f"--policy: unknown policy {policy!r}; registered: {', '.join(known)}")
    pairs = pairs if pairs is not None else Path(params.paths.pairs)
    out = out if out is not None else Path(params.paths.models_dir) / f"{policy}.ckpt"
    if not pairs.exists():
        fail(f"{pairs}: frame-pair cache not found; build it with `corract data pairs`")

    from corract.train import fit
    from pipeline import tracking

    extra: dict = {"git_commit": tracking.git_commit()}
    made: list = []  # the MLflow logger, once fit has decided whether it resumes
    monitor = None

    def make_loggers(resumed_run_id: str | None) -> list:
        """The MLflow logger: the resumed checkpoint's own run, or a new one set up here."""
        nonlocal monitor
        logger = tracking.make_logger(params, policy, run_id=resumed_run_id)
        made.append(logger)
        extra["mlflow_run_id"] = logger.run_id
        if logger.run_id != resumed_run_id:  # a new run: its params, tags and input
            flat = tracking.flat_params(params, policy, pairs=str(pairs), out=str(out))
            logger.log_hyperparams(flat)
            logger.experiment.set_tag(
                logger.run_id, "corract.load", tracking.LOAD_POLICY.format(name=out.name)
            )
            tracking.log_pairs_input(logger.experiment, logger.run_id, pairs)
        monitor = tracking.system_metrics(logger.run_id, tracking.tracking_uri(params))
        monitor.start()
        return [logger]

    try:
        result = fit(
            params,
            policy,
            pairs,
            out,
            epochs=epochs,
            max_steps=max_steps,
            loggers=make_loggers if track else None,
            progress=progress,
            extra=extra,
        )
    except BaseException:
        if track and not made:  # failed before fit made the logger: the attempt is a run too
            with contextlib.suppress(Exception):  # the error raised below is the one to see
                make_loggers(None)
        for logger in made:  # errors before Trainer.fit would leave the run RUNNING
            logger.finalize("failed")
        raise
    finally:
        if monitor is not None:
            monitor.finish()
    if result.checkpoint is None:  # a non-zero DDP rank: rank zero writes and logs
        return
    metrics_path = result.checkpoint.with_suffix(".json")
    for logger in made:
        tracking.log_result(logger, result.metrics, [result.checkpoint, metrics_path])
    m = result.metrics
    val = f" val_loss {m['val_loss']:.4g}" if "val_loss" in m else ""
    stolen = "" if m.get("cpu_steal") is None else f" ({m['cpu_steal']:.0%} of the CPU stolen)"
    typer.echo(
        f"{policy}: {m['epochs']} epochs, {m['steps']} steps, train_loss {m['train_loss']:.4g}"
        f"{val}, {m['samples_per_s']:.1f} samples/s{stolen} -> {result.checkpoint}, "
        f"{metrics_path}"
    )


@app.command("init-tracking")
def init_tracking(
    profile: str = profile_option(),
    params_file: Path = params_option(),
) -> None:
    """Create the MLflow database and experiment (once, before parallel training runs)."""
    from corract.compose import params_from_cli
    from pipeline import tracking

    params = params_from_cli(params_file, profile)
    uri = tracking.tracking_uri(params)
    exp_id = tracking.ensure_experiment(uri)
    typer.echo(f"MLflow experiment {tracking.EXPERIMENT!r} (id {exp_id}) at {uri}")
