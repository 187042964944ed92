"""The simulated capture bench: PIPER_X arm, compliant dual-axis stage, cameras, scenarios.

`sim` never imports `corract` or `pipeline`. Entry points: `make_env(scenario, seed, config,
**overrides)`, `SCENARIOS` (name -> Scenario class), `registered_scenarios()`.

The env side (PyBullet, OpenCV, gymnasium) loads on first use, so `import sim.config` stays light.
"""

from __future__ import annotations

from typing import Any

from sim.config import CAMERA_NAMES, JOINT_NAMES, SimConfig

_LAZY = {
    "CaptureEnv": ("sim.env", "CaptureEnv"),
    "make_env": ("sim.env", "make_env"),
    "SCENARIOS": ("sim.scenarios", "REGISTRY"),
    "UnknownNameError": ("sim.scenarios", "UnknownNameError"),
    "registered_scenarios": ("sim.scenarios", "registered_scenarios"),
}


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'sim' has no attribute {name!r}")
    import importlib

    module, attr = _LAZY[name]
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


__all__ = [
    "CAMERA_NAMES",
    "JOINT_NAMES",
    "SCENARIOS",
    "CaptureEnv",
    "SimConfig",
    "UnknownNameError",
    "make_env",
    "registered_scenarios",
]
