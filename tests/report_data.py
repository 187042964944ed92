"""Synthetic evaluation folders for the report's tests (tests/test_report.py): episodes of a
designed outcome per policy and scenario, written the way `corract eval` writes them."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from corract.evaluate import EvalSpec, episode_row, summarize
from corract.rollout import Trace
from pipeline.commands.eval import _write_outputs
from sim.config import JOINT_NAMES, SimConfig
from sim.platform import HOME_Q

MAIN = ("standard", "low_light", "camera_occlusion", "target_occlusion", "target_maneuver")
N = 20  # episodes per main scenario
# designed per policy: strict successes, relaxed successes (per main scenario), MASD / jerk scale,
# prediction noise (cluster divergence) and action noise
DESIGN = {
    "corract": {"strict": 18, "relaxed": 19, "masd": 0.05, "jerk": 2.0, "div": 0.002},
    "act": {"strict": 6, "relaxed": 8, "masd": 0.08, "jerk": 3.0, "div": 0.004},
    "dp": {"strict": 0, "relaxed": 10, "masd": 2.0, "jerk": 30.0, "div": 0.01},
}
# Monte Carlo: corract 2 episodes per cell, 2 failures of 50; act 1 per cell, 5 of 25 succeed.
# Grayscale (1 per cell): corract succeeds on cells 0..14 (15/20), act on 0..2 (3/20).
JOINT_WEIGHTS = np.array([1.0, 1.2, 0.8, 0.6, 0.7, 0.9])  # MASD/jerk of joint j = scale * w_j


def _trace(rng: np.random.Generator, noise: float, success: bool, relaxed: bool, masd, jerk):
    """A 30-step synthetic episode: a smooth reach, chunks predicted around it, a grasp at 20."""
    T, k = 30, 5
    q0 = np.r_[HOME_Q, 0.05]
    path = q0 + np.linspace(0, 1, T + k)[:, None] * np.r_[0.2, 0.1, -0.1, 0, 0, 0, -0.04]
    tr = Trace()
    tr.qpos = [path[0], *path[1 : T + 1]]
    tr.actions = [path[t + 1] for t in range(T)]
    tr.effort = [rng.normal(0, 1, 7) for _ in range(T)]
    tr.grasped = [relaxed and t >= 20 for t in range(T)]
    tr.chunks = [(t, path[t + 1 : t + 1 + k] + rng.normal(0, noise, (k, 7))) for t in range(T)]
    tr.steps, tr.wall_seconds = T, 1.5
    tr.info = {
        "is_success": success,
        "relaxed_success": relaxed,
        "grasped": relaxed,
        "target_speed": 0.0 if relaxed else 0.01,
        "at_rest_seconds": 0.5 if relaxed else 0.0,  # the last 5 steps
        "target_lost": False,
        "masd": dict(zip(JOINT_NAMES[:6], masd, strict=True)),
        "rms_jerk": dict(zip(JOINT_NAMES[:6], jerk, strict=True)),
    }
    return tr


def write_eval_dir(root: Path, model, policy: str, scenario: str, outcomes: list[dict]) -> Path:
    """One eval folder; `outcomes`: per episode {cell, seed, success, relaxed, masd, jerk, div}."""
    rng = np.random.default_rng(len(policy) * 100 + len(scenario))
    spec = EvalSpec(
        policy=policy,
        checkpoint=None,
        scenario=scenario,
        cells=tuple(sorted({o["cell"] for o in outcomes})),
        seeds=tuple(sorted({o["seed"] for o in outcomes})),
        sim=SimConfig(),
        gap=1,
        latency_ms=20.0,
        keep_traces=2,
        record=0,
    )
    results, rows = [], []
    base_row = None
    for i, o in enumerate(outcomes):
        cell = None if o["cell"] < 0 else o["cell"]
        if i < spec.keep_traces:
            tr = _trace(rng, o["div"], o["success"], o["relaxed"], o["masd"], o["jerk"])
            row, extra = episode_row(spec, tr, model, cell, o["seed"])
            base_row = base_row or dict(row)
        else:
            row, extra = dict(base_row), None
            row.update(cell=o["cell"], seed=o["seed"], success=o["success"])
            row.update(relaxed_success=o["relaxed"], grasped=o["relaxed"], stopped=o["relaxed"])
            for j, m, g in zip(JOINT_NAMES[:6], o["masd"], o["jerk"], strict=True):
                row[f"masd_{j}"], row[f"rms_jerk_{j}"] = float(m), float(g)
        row["divergence_ee"] = o["div"]  # the designed value (a trace's own is near it)
        row["latency_source"] = "test"
        rows.append(row)
        results.append({"row": row, "trace": extra, "frames": []})
    metrics = {"policy": policy, "scenario": scenario, "profile": "smoke", "workers": 2}
    metrics |= summarize(rows)
    out = root / f"{policy}-{scenario}"
    out.mkdir(parents=True)
    _write_outputs(out, spec, results, rows, metrics)
    return out


def episode_scales(strict: int, relaxed: int) -> np.ndarray:
    """MASD scale per episode: 1 + 0.01 i, and 5x for a relaxed success that fails strictly (its
    MASD must break the J1 limit, as the bench's rule has it)."""
    i = np.arange(N)
    return (1.0 + 0.01 * i) * np.where((i >= strict) & (i < relaxed), 5.0, 1.0)


def main_outcomes(policy: str, strict: int, relaxed: int, masd: float, jerk: float, div: float):
    out = []
    for i, g in enumerate(episode_scales(strict, relaxed)):
        f = 1.0 + 0.01 * i
        out.append(
            {
                "cell": -1,
                "seed": 100 + i,
                "success": i < strict,
                "relaxed": i < relaxed,
                "masd": masd * g * JOINT_WEIGHTS,
                "jerk": jerk * f * JOINT_WEIGHTS,
                "div": div * f,
            }
        )
    return out


def grid_outcomes(cells: int, per_cell: int, ok, d: dict):
    out = []
    for c in range(cells):
        for s in range(per_cell):
            good = ok(c, s)
            m = d["masd"] * JOINT_WEIGHTS
            out.append(
                {
                    "cell": c,
                    "seed": 100 + s,
                    "success": good,
                    "relaxed": good,
                    "masd": m,
                    "jerk": d["jerk"] * JOINT_WEIGHTS,
                    "div": d["div"],
                }
            )
    return out
