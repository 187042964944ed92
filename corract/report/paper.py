"""The paper's reported numbers: the one place the report takes them from.

Source: "Learning Smooth and Robust Space Robotic Manipulation of Dynamic Target via Inter-frame
Correlation" (shared/paper/000_d4312b343be99783.txt; summarised in shared/REFERENCE.md):
- success (%): section "Experiment Results", text and radar chart (Fig. RadarChart): Ours 96 / 82 /
  90 / 71.4 / 51.4, vanilla ACT 60 / 54 / 19 / 26.1 / 33.3 "when the safety constraints for
  manipulation smoothness were applied" (strict); DP only "relaxed" (no oscillation criterion):
  51 / 42 / 33 / 33 / 23. Order: Standard, Low-light, Camera occlusion, Target occlusion, Target
  maneuver.
- oscillation: Table "Quantitative comparison of policy oscillations" (tab:combined_results), MASD
  (rad/s^2) / RMS jerk (rad/s^3), "calculated as the average across all joints"; the paper gives no
  control rate.
- MASD limits (J1 0.178, J2 0.255 rad/s^2): section "Experiment Results".

Monte Carlo and grayscale are figures without numbers (nothing to put here).
"""

from __future__ import annotations

# The five scenarios of the paper's tables, in its success-table order, and their grids.
MAIN_SCENARIOS = (
    "standard",
    "low_light",
    "camera_occlusion",
    "target_occlusion",
    "target_maneuver",
)
GRID_SCENARIOS = ("monte_carlo", "grayscale")
SCENARIO_LABELS = {
    "standard": "Standard",
    "low_light": "Low-light",
    "camera_occlusion": "Camera occl.",
    "target_occlusion": "Target occl.",
    "target_maneuver": "Target maneuver",
    "monte_carlo": "Monte Carlo",
    "grayscale": "Grayscale",
}
POLICY_ORDER = ("corract", "act", "dp", "expert")
POLICY_LABELS = {"corract": "corract (Ours)", "act": "Vanilla ACT", "dp": "DP", "expert": "expert"}

# success %, strict (grasp, stop, MASD J1/J2 within limits)
SUCCESS = {
    "corract": dict(zip(MAIN_SCENARIOS, (96.0, 82.0, 90.0, 71.4, 51.4), strict=True)),
    "act": dict(zip(MAIN_SCENARIOS, (60.0, 54.0, 19.0, 26.1, 33.3), strict=True)),
}
# success %, relaxed (grasp and stop; no oscillation criterion): reported for DP only
RELAXED_SUCCESS = {
    "dp": dict(zip(MAIN_SCENARIOS, (51.0, 42.0, 33.0, 33.0, 23.0), strict=True)),
}
# (MASD rad/s^2, RMS jerk rad/s^3), mean over joints; the table's "Normal" is our "standard"
OSCILLATION = {
    "dp": {
        "standard": (13.73, 37.99),
        "camera_occlusion": (14.22, 36.86),
        "target_occlusion": (16.07, 37.98),
        "target_maneuver": (14.79, 36.21),
        "low_light": (15.88, 38.04),
    },
    "act": {
        "standard": (0.231, 8.87),
        "camera_occlusion": (0.236, 9.26),
        "target_occlusion": (0.269, 11.03),
        "target_maneuver": (0.241, 8.26),
        "low_light": (0.259, 10.42),
    },
    "corract": {
        "standard": (0.167, 5.71),
        "camera_occlusion": (0.199, 6.48),
        "target_occlusion": (0.181, 6.33),
        "target_maneuver": (0.167, 5.86),
        "low_light": (0.204, 7.64),
    },
}
MASD_LIMITS = {"j1": 0.178, "j2": 0.255}


def paper_success(policy: str, scenario: str) -> float | None:
    return SUCCESS.get(policy, {}).get(scenario)


def paper_relaxed(policy: str, scenario: str) -> float | None:
    return RELAXED_SUCCESS.get(policy, {}).get(scenario)


def paper_oscillation(policy: str, scenario: str) -> tuple[float, float] | tuple[None, None]:
    return OSCILLATION.get(policy, {}).get(scenario, (None, None))


def scenario_order(names: set[str] | list[str]) -> list[str]:
    """The paper's scenarios first (table order), then the grids, then any other by name."""
    known = [*MAIN_SCENARIOS, *GRID_SCENARIOS]
    return [s for s in known if s in names] + sorted(set(names) - set(known))


def policy_order(names: set[str] | list[str]) -> list[str]:
    return [p for p in POLICY_ORDER if p in names] + sorted(set(names) - set(POLICY_ORDER))
