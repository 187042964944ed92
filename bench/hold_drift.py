"""Hold drift: how fast a held target moves when a policy's command carries a constant error.

    .venv/bin/python bench/hold_drift.py --out results/velocity/hold_drift.json

Why: corract models with relative joint targets (a = qpos_t + offset) hold grasped targets that
never come to rest, while absolute-target models stop some. This measures the mechanism on the
bench alone, with no learned model: the scripted expert grasps the target of `standard` and brings
it to rest (grasped and below `sim.rest_speed` for `--settle` s); from then on a synthetic policy
drives the arm for `--seconds` s through corract's own `Executor` (the temporal aggregation,
chunk size and k of params.yaml), predicting at every query
- `relative`: chunk = qpos_t + eps * u, the command of a relative-target policy whose offset is off
  by eps (what it should predict at rest is 0);
- `absolute`: chunk = q_rest + eps * u, an absolute-target policy whose pose is off by eps;
where u = (+1, -1, +1, -1, +1, -1) on the six arm joints and the gripper keeps the expert's
command. The target's speed is recorded at every step; the episode's own success test is disabled
(`rest_hold_seconds` set beyond the episode) so it runs to the end.
"""

from __future__ import annotations

import argparse
import platform as host
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import sim
from corract.compose import params_from_cli
from corract.data.atomic import write_json
from corract.rollout import Executor
from sim.expert import ScriptedExpert

U = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
MODES = ("relative", "absolute")


def run_one(p: Any, seed: int, mode: str, eps_mrad: float, settle: float, seconds: float) -> dict:
    cfg = p.sim
    env = sim.make_env("standard", seed=seed, config=cfg, rest_hold_seconds=1e6)
    obs, info = env.reset(seed=seed)
    expert = ScriptedExpert.from_env(env, seed=seed)
    expert.reset(obs, info, seed=seed)
    inf, chunk = p.inference, p.data.chunk_size
    ex = Executor(
        latency=0,
        aggregate=inf.temporal_agg,
        n_action_steps=inf.n_action_steps,
        agg_k=inf.agg_k,
        agg_convention=inf.agg_convention,
    )
    settle_steps, run_steps = round(settle * cfg.control_hz), round(seconds * cfg.control_hz)
    rest, step, start, q_rest, speeds = 0, 0, None, None, []
    done = False
    while not done and (start is None or step < start + run_steps):
        a = expert.act(obs, info)  # the expert keeps running: its gripper command is used
        if start is None:
            rest = rest + 1 if info["grasped"] and info["target_speed"] < cfg.rest_speed else 0
            if rest >= settle_steps:
                start, q_rest = step, a[:6].copy()
                ex.reset(a)
        if start is not None:
            if ex.wants_query(step):
                base = obs["qpos"][:6] if mode == "relative" else q_rest
                c = np.tile(np.append(base + 1e-3 * eps_mrad * U, a[6]), (chunk, 1))  # (chunk, 7)
                ex.add(step, c.astype(np.float32))
            grip = a[6]
            a = ex.action(step).copy()
            a[6] = grip
        obs, _, terminated, truncated, info = env.step(a)
        done = terminated or truncated
        step += 1
        if start is not None:
            speeds.append(float(info["target_speed"]))
    env.close()
    s = np.array(speeds) * 1000.0  # mm/s
    hz = cfg.control_hz
    return {
        "seed": seed,
        "mode": mode,
        "eps_mrad": eps_mrad,
        "started": start is not None,
        "steps": len(s),
        "grasped_at_end": bool(info["grasped"]),
        "speed_1s_mm_s": float(s[hz - 1]) if len(s) >= hz else None,
        "speed_end_mm_s": float(s[-1]) if len(s) else None,
        "speed_last_half_mean_mm_s": float(s[len(s) // 2 :].mean()) if len(s) else None,
        "at_rest_end": bool(len(s) and s[-1] < cfg.rest_speed * 1000.0),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/velocity/hold_drift.json"))
    ap.add_argument("--params", default=None, help="params file (default ./params.yaml)")
    ap.add_argument("--profile", default=None, help="compose this profile instead of params.yaml")
    ap.add_argument("--seeds", default="100000,100001,100002")
    ap.add_argument("--eps", default="0,0.25,1,3", help="command errors, mrad")
    ap.add_argument("--settle", type=float, default=1.0, help="s at rest before the switch")
    ap.add_argument("--seconds", type=float, default=10.0, help="s driven by the synthetic policy")
    args = ap.parse_args(argv)
    p = params_from_cli(args.params, args.profile)
    seeds = [int(s) for s in args.seeds.split(",")]
    epss = [float(e) for e in args.eps.split(",")]
    t0 = time.perf_counter()
    rows = []
    for seed in seeds:
        for mode in MODES:
            for eps in epss:
                rows.append(run_one(p, seed, mode, eps, args.settle, args.seconds))
                r = rows[-1]
                head = f"seed {seed} {mode:8s} eps {eps:4.2f} mrad:"
                if not r["started"]:  # the expert never brought it to rest: nothing to measure
                    print(f"{head} target never at rest under the expert, skipped", flush=True)
                    continue
                print(
                    f"{head} speed after 1 s {r['speed_1s_mm_s']:.2f}, "
                    f"end {r['speed_end_mm_s']:.2f} mm/s",
                    flush=True,
                )
    summary = {}
    for mode in MODES:
        for eps in epss:
            sel = [r for r in rows if r["mode"] == mode and r["eps_mrad"] == eps and r["started"]]
            ends = [r["speed_end_mm_s"] for r in sel]
            summary[f"{mode}/{eps:g}"] = {
                "episodes": len(sel),
                "speed_end_mm_s_mean": float(np.mean(ends)) if ends else None,
                "speed_end_mm_s_max": float(np.max(ends)) if ends else None,
                "at_rest_end": sum(r["at_rest_end"] for r in sel),
            }
    write_json(
        args.out,
        {
            "benchmark": "hold_drift",
            "machine": host.processor() or host.machine(),
            "rest_speed_mm_s": p.sim.rest_speed * 1000.0,
            "control_hz": p.sim.control_hz,
            "executor": {
                "temporal_agg": p.inference.temporal_agg,
                "agg_k": p.inference.agg_k,
                "n_action_steps": p.inference.n_action_steps,
                "agg_convention": p.inference.agg_convention,
                "chunk_size": p.data.chunk_size,
            },
            "settle_s": args.settle,
            "seconds": args.seconds,
            "wall_s": time.perf_counter() - t0,
            "summary": summary,
            "rows": rows,
        },
    )
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
