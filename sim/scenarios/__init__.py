"""Scenario families, one small module each; importing this package fills `REGISTRY`.

Add a scenario: write a module here with a `Scenario` subclass decorated `@register("name")`
(parameters as a frozen dataclass `Params`) and import it below; the tests parametrize over the
registry, so the new scenario is checked by them.
"""

from sim.scenarios import (  # noqa: F401  (register)
    grids,
    lens,
    low_light,
    maneuver,
    occlusion,
    standard,
)
from sim.scenarios.base import (
    REGISTRY,
    EpisodeStart,
    Scenario,
    UnknownNameError,
    get_scenario,
    register,
)


def registered_scenarios() -> list[str]:
    return sorted(REGISTRY)


__all__ = [
    "REGISTRY",
    "EpisodeStart",
    "Scenario",
    "UnknownNameError",
    "get_scenario",
    "register",
    "registered_scenarios",
]
