"""`corract model ...` commands.

`corract model summary --policy P --profile PROFILE [--json]` builds the policy at that profile's
sizes and runs it once on a dummy batch-1 observation: parameter counts, feature-map, encoder-token
and (corract) cost-volume / cost-CNN shapes are measured during that pass, not computed.
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from pipeline.commands import fail, params_option, profile_option

app = typer.Typer(help="model commands", no_args_is_help=True)


@app.command("summary")
def summary(
    policy: str = typer.Option(..., "--policy", help="registered policy name: act, corract, dp"),
    profile: str = profile_option(),
    params_file: Path = params_option(),
    as_json: bool = typer.Option(False, "--json", help="print JSON instead of a table"),
    seed: int = typer.Option(0, help="seed of the weights and the dummy input"),
) -> None:
    """Parameter count and measured shapes of one policy at one profile."""
    from corract.compose import params_from_cli
    from corract.policies.registry import registered_policies
    from corract.policies.summary import summarize_profile

    params = params_from_cli(params_file, profile)
    if policy not in registered_policies():
        fail(f"--policy: unknown policy {policy!r}; registered: {registered_policies()}")
    out = summarize_profile(params, policy, seed)
    if as_json:
        print(json.dumps(out, indent=2))
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{policy} @ {out['profile']}")
    table.add_column("quantity")
    table.add_column("value")
    for key, value in out.items():
        if value is not None:
            table.add_row(key, f"{value:,}" if isinstance(value, int) else str(value))
    Console().print(table)
