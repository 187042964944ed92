"""target_occlusion: hidden fractions, occluder/target correlation and render cost, as JSON.

    .venv/bin/python bench/occlusion.py --out results/bench/occlusion.json

At the image size of params.yaml (or `--profile P`; cpu: 96x128) it runs `--episodes` seeded
target_occlusion episodes twice: with the arm held at its start pose (`hold`) and with the scripted
expert acting (`expert`). Every frame is measured with `sim.scenarios.visibility.inspect_target`
(segmentation masks, occluders in place and parked; the hand-eye camera on its wide pinhole
render). Per mode and camera:
- `hidden_fraction`: share of an episode's frames (with the target in view) in which at most
  `visible_limit` of the target's pixels stays visible; mean, min, max over the episodes;
- `fully_hidden_fraction`: the same for frames with none of it visible;
- `goal_error`: hidden fraction minus the episode's goal for that camera (the sweep's design);
- `correlation` (fixed cameras): Pearson r between the occluders' and the target's image-space
  centres (u with u, v with v), pooled over the episodes (every `--sample-every`-th frame with
  both in view), and the same r for the old follow-the-target panel's centre as a control.
Render cost: `env.step` of `standard` and of `target_occlusion` (same seeds, the arm held) timed
alternately, one step each, so load from other processes on shared cores hits both alike.
"""

from __future__ import annotations

import argparse
import json
import os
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
from sim.expert import ScriptedExpert
from sim.scenarios.occlusion import HAND_EYE_APPROACH_HIDDEN
from sim.scenarios.visibility import box_centre_in_view, inspect_target

FIXED = ("global_front", "global_side")


def run_episode(cfg, seed: int, mode: str, sample_every: int) -> dict[str, Any]:
    env = sim.make_env("target_occlusion", seed=seed, config=cfg)
    base = env.unwrapped
    limit = base.scenario.params.visible_limit
    obs, info = env.reset()
    expert = None
    if mode == "expert":
        expert = ScriptedExpert.from_env(env, seed=seed)
        expert.reset(obs, info, seed=seed)
    hold = np.append(base.platform.joint_targets, 0.07).astype(np.float32)
    visible: dict[str, list[float]] = {c: [] for c in base.cameras.names}
    centres: dict[str, list] = {c: [] for c in FIXED if c in base.cameras.names}
    step, done = 0, False
    while not done:
        views = inspect_target(env)
        for cam, view in views.items():
            visible[cam].append(view.visible)
        if step % sample_every == 0:
            for cam in centres:
                v = views[cam]
                if v.occluder_centre is not None and v.target_centre is not None:
                    old = box_centre_in_view(env, cam, info["target_pose"])
                    centres[cam].append((v.occluder_centre, v.target_centre, old))
        action = expert.act(obs, info) if expert is not None else hold
        obs, _, term, trunc, info = env.step(action)
        step, done = step + 1, term or trunc
    goals = {c: s.goal for c, s in zip(base.cameras.names, base.scenario.sweeps, strict=True)}
    env.close()
    out: dict[str, Any] = {"seed": seed, "steps": step, "is_success": bool(info["is_success"])}
    for cam, vs in visible.items():
        v = np.array(vs)
        seen = v[np.isfinite(v)]
        out[cam] = {
            "hidden_fraction": float(np.mean(seen <= limit)) if len(seen) else None,
            "fully_hidden_fraction": float(np.mean(seen == 0)) if len(seen) else None,
            "in_view_fraction": float(np.isfinite(v).mean()),
            "goal": goals[cam],
        }
    out["_centres"] = centres
    return out


def _r(pairs: list) -> list[float]:
    a, b = (np.array(x) for x in zip(*pairs, strict=True))  # (N, 2) each
    return [float(np.corrcoef(a[:, i], b[:, i])[0, 1]) for i in range(2)]


def _stats(values: list[float]) -> dict[str, float]:
    v = np.array(values, float)
    return {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max())}


def summarise(episodes: list[dict[str, Any]], cameras: tuple[str, ...]) -> dict[str, Any]:
    out: dict[str, Any] = {
        "episodes": len(episodes),
        "successes": sum(e["is_success"] for e in episodes),
        "mean_steps": float(np.mean([e["steps"] for e in episodes])),
        "cameras": {},
    }
    for cam in cameras:
        hid = [e[cam]["hidden_fraction"] for e in episodes]
        out["cameras"][cam] = {
            "hidden_fraction": _stats(hid),
            "fully_hidden_fraction": _stats([e[cam]["fully_hidden_fraction"] for e in episodes]),
            "goal_error": _stats([h - e[cam]["goal"] for h, e in zip(hid, episodes, strict=True)]),
            "per_episode": [round(h, 4) for h in hid],
        }
        if cam in FIXED:
            samples = [s for e in episodes for s in e["_centres"][cam]]
            out["cameras"][cam]["correlation"] = {
                "samples": len(samples),
                "r_u_v": _r([(o, t) for o, t, _ in samples]),
                "old_panel_r_u_v": _r([(o, t) for _, t, o in samples if o is not None]),
            }
    return out


def render_cost(cfg, steps: int, seed: int) -> dict[str, Any]:
    """Median `env.step` time of standard and target_occlusion, steps interleaved."""
    envs = {n: sim.make_env(n, seed=seed, config=cfg) for n in ("standard", "target_occlusion")}
    for env in envs.values():
        env.reset()
    hold = np.append(envs["standard"].unwrapped.platform.joint_targets, 0.07).astype(np.float32)
    times: dict[str, list[float]] = {n: [] for n in envs}
    for _ in range(steps):
        for name, env in envs.items():
            t0 = time.perf_counter()
            _, _, term, trunc, _ = env.step(hold)
            times[name].append(time.perf_counter() - t0)
            if term or trunc:
                env.reset()
    env = envs["target_occlusion"]
    t0 = time.perf_counter()
    for _ in range(20):
        inspect_target(env)
    inspect_s = (time.perf_counter() - t0) / 20
    for e in envs.values():
        e.close()
    std, occ = (float(np.median(times[n])) for n in envs)
    ratios = np.array(times["target_occlusion"]) / np.array(times["standard"])
    return {
        "steps_timed": steps,
        "standard_env_step_s": std,
        "target_occlusion_env_step_s": occ,
        "overhead_s": occ - std,
        "ratio_median_paired": float(np.median(ratios)),
        "inspect_target_s": inspect_s,  # analysis only, never in the env's step
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="JSON file to write")
    ap.add_argument("--profile", default=None, help="compose ./conf with this profile")
    ap.add_argument("--params", type=Path, default=None, help="params file (./params.yaml)")
    ap.add_argument("--episodes", type=int, default=20, help="episodes per mode")
    ap.add_argument("--seed", type=int, default=0, help="first episode seed")
    ap.add_argument("--modes", nargs="+", default=["hold", "expert"], choices=["hold", "expert"])
    ap.add_argument("--sample-every", type=int, default=5, help="frames between centre samples")
    ap.add_argument("--cost-steps", type=int, default=150, help="env steps timed per scenario")
    args = ap.parse_args(argv)

    params = params_from_cli(args.params, args.profile)
    cfg = params.sim
    results: dict[str, Any] = {}
    for mode in args.modes:
        episodes = []
        for k in range(args.episodes):
            seed = args.seed + k
            print(f"[occlusion] {mode} episode {seed} ...", file=sys.stderr, flush=True)
            episodes.append(run_episode(cfg, seed, mode, args.sample_every))
        results[mode] = summarise(episodes, tuple(cfg.cameras))
    print("[occlusion] render cost ...", file=sys.stderr, flush=True)
    params = sim.SCENARIOS["target_occlusion"].Params()
    out: dict[str, Any] = {
        "image_height": cfg.image_height,
        "image_width": cfg.image_width,
        "control_hz": cfg.control_hz,
        "episode_seconds": cfg.episode_seconds,
        "stated": {
            "hidden_fraction": list(params.hidden_fraction),
            "hand_eye_approach_hidden": list(HAND_EYE_APPROACH_HIDDEN),
            "visible_limit": params.visible_limit,
        },
        "modes": results,
        "render_cost": render_cost(cfg, args.cost_steps, args.seed),
        "host": {
            "machine": host.machine(),
            "python": host.python_version(),
            "cpus": os.cpu_count(),
        },
    }
    write_json(args.out, out)
    summary = {
        mode: {
            cam: {k: round(v[k]["mean"], 3) for k in ("hidden_fraction", "fully_hidden_fraction")}
            for cam, v in r["cameras"].items()
        }
        for mode, r in results.items()
    }
    print(json.dumps({"summary": summary, "render_cost": out["render_cost"]}, indent=2))
    return out


if __name__ == "__main__":
    main()
