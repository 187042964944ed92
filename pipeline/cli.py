"""The `corract` command. Each group lives in pipeline/commands/<group>.py."""

from __future__ import annotations

import typer

import pipeline  # noqa: F401  (telemetry defaults)
from pipeline.commands import data, model, sim, train
from pipeline.commands import eval as eval_cmd
from pipeline.commands import limits as limits_cmd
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


@app.command("params")
def show_params(profile: str = typer.Option(None, help="smoke, cpu or paper")) -> None:
    """Print the resolved parameters of a profile as JSON."""
    import dataclasses
    import json

    from corract.config import load_params

    p = load_params(profile=profile)
    out = {f.name: getattr(p, f.name) for f in dataclasses.fields(p)}
    print(json.dumps(out, default=lambda o: dataclasses.asdict(o), indent=2))


def main() -> None:
    """Entry point: configuration and input errors print one clear line and exit non-zero."""
    import sys

    from corract.schema import ConfigError

    try:
        app()
    except (ConfigError, FileNotFoundError, KeyError, ValueError) as err:
        msg = err.args[0] if isinstance(err, KeyError) and err.args else err
        typer.secho(f"error: {msg}", fg="red", err=True)
        sys.exit(2)


if __name__ == "__main__":
    main()
