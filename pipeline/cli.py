"""The `corract` command. Each group lives in pipeline/commands/<group>.py."""

from __future__ import annotations

from pathlib import Path

import typer

import pipeline  # noqa: F401  (telemetry defaults)
from pipeline.commands import data, model, sim, train
from pipeline.commands import eval as eval_cmd
from pipeline.commands import limits as limits_cmd
from pipeline.commands import report as report_cmd
from pipeline.commands import sweep as sweep_cmd

app = typer.Typer(
    help="corract: inter-frame correlation ACT on a simulated capture bench.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)
app.add_typer(sim.app, name="sim", help="Run the simulated bench (rollouts, videos).")
app.add_typer(data.app, name="data", help="Record, ingest and cache demonstrations.")
app.add_typer(train.app, name="train", help="Train policies (Lightning, MLflow-tracked).")
app.add_typer(model.app, name="model", help="Inspect policies (summary).")
app.add_typer(sweep_cmd.app, name="sweep", help="Sweeps of DVC experiments (Prefect); summaries.")
eval_cmd.register(app)
limits_cmd.register(app)
report_cmd.register(app)


params_app = typer.Typer(
    help="Show the resolved parameters; compose params.yaml from conf/ (Hydra, as DVC does).",
    invoke_without_command=True,
)
app.add_typer(params_app, name="params")

PROFILE_OPT = typer.Option(
    None, "--profile", help="compose ./conf with this profile instead of reading --params"
)
SET_OPT = typer.Option(
    [], "--set", "-S", help="a Hydra override KEY=VALUE applied after the profile (repeatable)"
)
PARAMS_OPT = typer.Option(None, "--params", help="a resolved params file (default: ./params.yaml)")


def _print_params(params_file, profile, overrides) -> None:
    import dataclasses
    import json

    from corract.compose import compose_params, params_from_cli
    from corract.schema import ConfigError

    if overrides:
        if params_file is not None:
            raise ConfigError("--set composes ./conf: give it with --profile, not --params")
        p = compose_params(profile, overrides)
    else:
        p = params_from_cli(params_file, profile)
    out = {f.name: getattr(p, f.name) for f in dataclasses.fields(p)}
    print(json.dumps(out, default=lambda o: dataclasses.asdict(o), indent=2))


@params_app.callback()
def params_main(
    ctx: typer.Context,
    profile: str = PROFILE_OPT,
    overrides: list[str] = SET_OPT,
    params_file: Path = PARAMS_OPT,
) -> None:
    """Without a subcommand: print the resolved parameters as JSON (`params show`)."""
    if ctx.invoked_subcommand is None:
        _print_params(params_file, profile, overrides)


@params_app.command("show")
def params_show(
    profile: str = PROFILE_OPT,
    overrides: list[str] = SET_OPT,
    params_file: Path = PARAMS_OPT,
) -> None:
    """Print the resolved parameters as JSON: of ./params.yaml (or --params), or, with --profile
    and --set, of that composition of ./conf."""
    _print_params(params_file, profile, overrides)


@params_app.command("use")
def params_use(
    profile: str = typer.Argument(..., help="a profile of conf/profile/ (smoke, cpu, paper)"),
    overrides: list[str] = SET_OPT,
    out: Path = typer.Option(Path("params.yaml"), "--out", help="the file to write"),
    conf: Path = typer.Option(Path("conf"), "--conf", help="the Hydra config folder"),
) -> None:
    """Compose conf/ with PROFILE (and --set overrides) and write the resolved params.yaml
    atomically: the same composition `dvc exp run -S profile=PROFILE -S KEY=VALUE` does."""
    from corract.compose import write_params

    p = write_params(out, profile, overrides, conf)
    extra = f" with {' '.join(overrides)}" if overrides else ""
    typer.echo(f"wrote {out}: profile {p.profile}{extra} (composed from {conf})")


def main() -> None:
    """Entry point: configuration and input errors print one clear line and exit non-zero."""
    import sys

    from corract.schema import ConfigError
    from pipeline.commands import print_error

    try:
        app()
    except (ConfigError, FileNotFoundError, ValueError) as err:
        print_error(err)
        sys.exit(2)


if __name__ == "__main__":
    main()
