"""The simulated capture bench: PIPER_X arm, compliant dual-axis stage, cameras, scenarios.

`sim` never imports `corract` or `pipeline`. Entry points: `make_env(scenario, seed, config,
**overrides)`, `SCENARIOS` (name -> Scenario class), `registered_scenarios()`.
"""

from sim.config import CAMERA_NAMES, JOINT_NAMES, SimConfig
from sim.env import CaptureEnv, make_env
from sim.scenarios import REGISTRY as SCENARIOS
from sim.scenarios import UnknownNameError, registered_scenarios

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
