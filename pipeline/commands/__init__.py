"""One module per command group of the `corract` CLI; each exposes a typer app named `app`."""
