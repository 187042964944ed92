"""Why closed-loop episodes fail: how near the tool came to a fin, and the held target's speed.

    python results/nearest-hold/grasp_diag.py POLICY CHECKPOINT EPISODES FIRST_SEED [LATENCY_MS]

Runs `standard` episodes through the evaluation's own loop (`corract.evaluate`'s worker, params'
inference settings, one torch thread) and prints one line per episode:
- never grasped: the closest the tool centre came to either fin's grasp point, when the gripper
  was first commanded below half open and how far the tool was then;
- grasped: the grasp time, the held target's speed (mm/s) 1-15 s later, and when it first fell
  below `sim.rest_speed`. The expert brakes over 3 s from 1 s after the grasp.
Reads ./params.yaml (the profile the policy was trained with).
"""

from __future__ import annotations

import sys

import numpy as np

from corract.config import load_params
from corract.evaluate import _WORKER, EvalSpec, _init_worker
from corract.rollout import run_episode

LATER = (1, 2, 3, 4, 6, 8, 10, 15)  # s after the grasp


def main(policy: str, checkpoint: str, n: int, first: int, latency_ms: float) -> None:
    p = load_params("params.yaml")
    spec = EvalSpec(
        policy=policy,
        checkpoint=checkpoint,
        scenario="standard",
        cells=(None,),
        seeds=tuple(range(first, first + n)),
        sim=p.sim,
        gap=p.data.pair_gap,
        latency_ms=latency_ms,
        inference=p.inference,
    )
    _init_worker(spec)
    env, dt = _WORKER["env"], p.sim.control_dt
    log: list[tuple[float, float]] = []  # per step: gripper command, tool-to-nearest-fin (m)
    step = env.step

    def logged_step(action: np.ndarray):
        out = step(action)
        info = out[-1]
        fins = np.asarray(info["grasp_features"])[:, :3]
        gap = np.linalg.norm(fins - np.asarray(info["tcp_position"])[None], axis=1).min()
        log.append((float(action[6]), float(gap)))
        return out

    env.step = logged_step
    for seed in spec.seeds:
        log.clear()
        tr = run_episode(env, _WORKER["source"], _WORKER["executor"], seed)
        grip = np.array([g for g, _ in log])
        gap = np.array([d for _, d in log]) * 1000  # mm
        grasped = np.array(tr.grasped, bool)
        if not grasped.any():
            closing = np.nonzero(grip < 0.5 * grip.max())[0]
            when = (
                f"{closing[0] * dt:.1f} s at {gap[closing[0]]:.0f} mm" if len(closing) else "never"
            )
            print(
                f"seed {seed}: never grasped, lost {tr.info['target_lost']}; closest "
                f"{gap.min():.0f} mm at {np.argmin(gap) * dt:.1f} s; first close {when}"
            )
            continue
        i0 = int(np.argmax(grasped))
        speed = np.array(tr.target_speed)[i0:] * 1000  # mm/s from the grasp on
        below = np.nonzero(speed < p.sim.rest_speed * 1000)[0]
        rest = f"{below[0] * dt:.1f} s" if len(below) else "never"
        later = " ".join(
            f"{speed[round(s / dt)]:.1f}" if round(s / dt) < len(speed) else "-" for s in LATER
        )
        print(
            f"seed {seed}: grasped at {i0 * dt:.1f} s, ended {tr.steps * dt:.1f} s, holds at the "
            f"end {bool(grasped[-1])}; speed mm/s at +{','.join(map(str, LATER))} s: {later}; "
            f"first below rest after {rest}"
        )


if __name__ == "__main__":
    a = sys.argv[1:]
    if len(a) not in (4, 5):
        sys.exit(__doc__)
    main(a[0], a[1], int(a[2]), int(a[3]), float(a[4]) if len(a) == 5 else 24.2)
