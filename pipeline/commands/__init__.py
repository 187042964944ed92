"""One module per command group of the `corract` CLI; each exposes a typer app named `app`.

Every command that reads parameters takes `--params PATH` (a resolved params file, default
params.yaml in the current working directory) or `--profile NAME` (compose ./conf with that
profile instead; `corract.config.params_from_cli`). Every path resolves against the working
directory.
"""

import typer

PARAMS_HELP = "resolved params file (default: params.yaml in the working directory)"
PROFILE_HELP = "compose ./conf with this profile (smoke, cpu, paper) instead of reading --params"


def params_option() -> typer.models.OptionInfo:
    return typer.Option(None, "--params", help=PARAMS_HELP)


def profile_option() -> typer.models.OptionInfo:
    return typer.Option(None, "--profile", help=PROFILE_HELP)
