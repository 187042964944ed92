"""`corract model ...` commands."""

import typer

app = typer.Typer(help="model commands", no_args_is_help=True)
