"""`standard`: the paper's nominal experiment (default start, normal light, clean images)."""

from __future__ import annotations

from sim.scenarios.base import Scenario, register


@register("standard")
class Standard(Scenario):
    """Default start region, heading cone and speed range of SimConfig; nothing else."""
