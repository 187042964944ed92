"""Simulator throughput: control steps/s with rendering, and render-only time per frame.

    .venv/bin/python bench/sim_throughput.py --out results/bench/sim_throughput.json

For each profile (default: cpu and paper; image sizes and control rates composed from conf/) it
builds the `standard` env, lets the scripted expert drive it and measures:
- `env_step_s`: one `env.step` (physics substeps, grasp bookkeeping, info, three renders);
- `expert_act_s`: one `ScriptedExpert.act` (IK + re-plan), reported apart;
- `physics_step_s`: the physics substeps of one control step alone;
- `render_s`: one frame of each camera alone, and `render_all_s` of the three together (timed
  right after every timed step, same state; `env_step_over_render` is the median paired ratio);
- `steps_per_second`: control steps per second of the closed loop (env + expert).
Target (cpu profile): `env_step_s <= 1.2 * render_all_s` (`meets_target`). A cProfile of the cpu
profile's steps lists where the step time goes (`profile_top`), so a miss names its cause.
Times are medians over repeats on this machine (shared cores: expect some noise).
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import json
import os
import platform as host
import pstats
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import sim
from corract.compose import compose_params
from corract.data.atomic import write_json
from sim.cameras import Cameras
from sim.expert import ScriptedExpert

TARGET_RATIO = 1.2  # one control step may cost at most this times the render of its cameras


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def measure_profile(
    profile: str, steps: int, repeats: int, seed: int, profile_top: int
) -> dict[str, Any]:
    cfg = compose_params(profile).sim
    env = sim.make_env("standard", seed=seed, config=cfg)
    base = env.unwrapped
    expert = ScriptedExpert.from_env(env, seed=seed)
    obs, info = env.reset(seed=seed)
    expert.reset(obs, info, seed=seed)

    lighting = base.scenario.lighting()
    step_times, act_times, render_times = [], [], []
    profiler = cProfile.Profile()
    for i in range(2 * steps):  # first pass timed, second pass under the profiler
        profiled = i >= steps
        t0 = time.perf_counter()
        action = expert.act(obs, info)
        t1 = time.perf_counter()
        if profiled:
            profiler.enable()
        obs, _, term, trunc, info = env.step(action)
        if profiled:
            profiler.disable()
        t2 = time.perf_counter()
        if not profiled:
            # render-only of the same state right after the step: paired samples, so load from
            # other processes on shared cores shifts both sides of the ratio alike
            base.cameras.render(lighting)
            render_times.append(time.perf_counter() - t2)
            act_times.append(t1 - t0)
            step_times.append(t2 - t1)
        if term or trunc:
            obs, info = env.reset()
            expert.reset(obs, info)

    pl = base.platform
    render_each = {}
    for name in cfg.cameras:
        one = Cameras(
            pl.bc, dataclasses.replace(cfg, cameras=(name,)), pl.arm_id, pl.arm_links["link6"]
        )
        render_each[name] = _median_time(lambda one=one: one.render(lighting), repeats)
    render_all = float(np.median(render_times))
    # physics alone, from a saved state so the measured episode is not disturbed
    state = pl.bc.saveState()
    physics = _median_time(lambda: pl.step_physics(cfg.substeps), repeats)
    pl.bc.restoreState(state)
    env.close()

    env_step = float(np.median(step_times))
    act = float(np.median(act_times))
    stats = pstats.Stats(profiler)
    total = sum(v[2] for v in stats.stats.values()) or 1.0
    top = sorted(stats.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:profile_top]
    return {
        "image_height": cfg.image_height,
        "image_width": cfg.image_width,
        "control_hz": cfg.control_hz,
        "substeps": cfg.substeps,
        "steps_timed": steps,
        "env_step_s": env_step,
        "expert_act_s": act,
        "physics_step_s": physics,
        "render_s": render_each,
        "render_all_s": render_all,
        "env_step_over_render": float(np.median(np.array(step_times) / np.array(render_times))),
        "steps_per_second": 1.0 / (env_step + act),
        "env_steps_per_second": 1.0 / env_step,
        "real_time_factor": (1.0 / cfg.control_hz) / (env_step + act),
        "profile_top": [
            {
                "function": f"{Path(k[0]).name}:{k[1]}({k[2]})",
                "self_s_per_step": v[2] / steps,
                "share": v[2] / total,
            }
            for k, v in top
        ],
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="JSON file to write")
    ap.add_argument("--profiles", nargs="+", default=["cpu", "paper"])
    ap.add_argument("--steps", type=int, default=60, help="control steps timed at the cpu profile")
    ap.add_argument(
        "--paper-steps", type=int, default=15, help="control steps timed at the paper profile"
    )
    ap.add_argument(
        "--repeats", type=int, default=15, help="repeats of each render / physics timing"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--profile-top", type=int, default=12, help="functions listed in profile_top")
    args = ap.parse_args(argv)

    results = {}
    for prof in args.profiles:
        steps = args.paper_steps if prof == "paper" else args.steps
        repeats = max(3, args.repeats // 3) if prof == "paper" else args.repeats
        print(f"[sim_throughput] {prof}: {steps} steps ...", file=sys.stderr, flush=True)
        results[prof] = measure_profile(prof, steps, repeats, args.seed, args.profile_top)
    out: dict[str, Any] = {
        "profiles": results,
        "target": f"cpu profile: env_step_s <= {TARGET_RATIO} x render_all_s",
        "host": {
            "machine": host.machine(),
            "python": host.python_version(),
            "cpus": os.cpu_count(),
        },
    }
    if "cpu" in results:
        out["meets_target"] = bool(results["cpu"]["env_step_over_render"] <= TARGET_RATIO)
    write_json(args.out, out)
    summary = {
        k: {m: v[m] for m in ("env_step_s", "render_all_s", "steps_per_second")}
        for k, v in results.items()
    }
    print(json.dumps({"summary": summary, "meets_target": out.get("meets_target")}, indent=2))
    return out


if __name__ == "__main__":
    main()
