"""`corract limits`: the spacecraft's joint acceleration limits, derived from the arm's URDF.

Writes a JSON (`--out`, atomically) with, per joint: the equivalent inertia at the worst (fully
extended) configuration, alpha_max = wheel torque / I_eq, the paper's value, and the MASD limit
the success criterion uses (params `sim.masd_limits`, default: the paper's).
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from pipeline.commands import params_option, profile_option


def register(app: typer.Typer) -> None:
    @app.command("limits")
    def limits_command(
        out: Path = typer.Option(Path("results/limits.json"), help="output JSON"),
        urdf: Path = typer.Option(None, help="arm URDF (default: the bench's piper_x.urdf)"),
        profile: str = profile_option(),
        params_file: Path = params_option(),
    ) -> None:
        """Derive J1/J2 acceleration limits from a 300 kg base and 0.1 N m wheels."""
        from corract.compose import params_from_cli
        from corract.data.atomic import atomic_file
        from corract.spacecraft import PAPER_ALPHA_MAX, derive_limits
        from sim.geometry import ARM_URDF

        params = params_from_cli(params_file, profile)
        urdf = urdf or ARM_URDF
        if not urdf.is_file():
            raise FileNotFoundError(f"{urdf}: URDF not found")
        derived = derive_limits(urdf, params.spacecraft)
        result = {
            "base_mass_kg": params.spacecraft.base_mass,
            "wheel_torque_nm": params.spacecraft.wheel_torque,
            "urdf": str(urdf),
            "joints": {},
        }
        for joint, d in derived.items():
            short = f"j{joint.removeprefix('joint')}"
            result["joints"][short] = {
                "equivalent_inertia_kgm2": d["inertia"],
                "alpha_max_derived": d["alpha_max"],
                "alpha_max_paper": PAPER_ALPHA_MAX.get(joint),
                "masd_limit_used": params.sim.masd_limits.get(short),
                "worst_configuration_rad": d["worst_q"],
            }
        with atomic_file(out) as tmp:
            tmp.write_text(json.dumps(result, indent=2) + "\n")
        for j, r in result["joints"].items():
            typer.echo(
                f"{j}: I_eq {r['equivalent_inertia_kgm2']:.3f} kg m^2 -> alpha_max "
                f"{r['alpha_max_derived']:.3f} rad/s^2 (paper {r['alpha_max_paper']}, used "
                f"{r['masd_limit_used']})"
            )
