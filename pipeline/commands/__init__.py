"""One module per command group of the `corract` CLI; each exposes a typer app named `app`.

Every command that reads parameters takes `--params PATH` (a resolved params file, default
params.yaml in the current working directory) or `--profile NAME` (compose ./conf with that
profile instead; `corract.compose.params_from_cli`). Every path resolves against the working
directory.

Errors, one way: a bad input raises `corract.schema.ConfigError` (or ValueError /
FileNotFoundError) naming the file, field and expectation, or the command calls `fail(message)`;
either way the user sees one line `error: <message>` on stderr and the exit status is 2
(`pipeline.cli.main` catches those exceptions; `fail` works under CliRunner too).
"""

from typing import NoReturn

import typer

PARAMS_HELP = "resolved params file (default: params.yaml in the working directory)"
PROFILE_HELP = "compose ./conf with this profile (smoke, cpu, paper) instead of reading --params"


def params_option() -> typer.models.OptionInfo:
    return typer.Option(None, "--params", help=PARAMS_HELP)


def profile_option() -> typer.models.OptionInfo:
    return typer.Option(None, "--profile", help=PROFILE_HELP)


def print_error(message: object) -> None:
    """The one error line of the CLI: `error: <message>` in red on stderr."""
    typer.secho(f"error: {message}", fg="red", err=True)


def fail(message: object) -> NoReturn:
    """Stop the command with `error: <message>` and exit status 2."""
    print_error(message)
    raise typer.Exit(2)
