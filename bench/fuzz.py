"""Random-action fuzz of the bench: every scenario, four kinds of bad or wild actions.

    .venv/bin/python bench/fuzz.py --episodes 1000 --out results/bench/fuzz.json

Episodes are spread round-robin over every registered scenario and every action mode; one env per
scenario is reused for all its episodes (reset re-seeds it), so anything an episode leaves behind
shows in the next ones. Modes (`MODES`):
- `uniform`: uniform within the action space;
- `bang_bang`: every element at its low or high limit, each flipping with probability
  `BANG_BANG_FLIP` per step;
- `out_of_range`: uniform in three times the range (around its centre): the env clips;
- `non_finite`: uniform, but with probability `NON_FINITE_PROB` per step one element is NaN or
  +-inf; the env must raise ValueError (counted as `rejected`) and the episode goes on with a
  finite action.
Checks on every observation: finite, inside `observation_space`; the workpiece on the bench (its
height within `Z_TOLERANCE` of `MOUNT_Z`, x/y inside the stage travel `STAGE_X` x `STAGE_Y`, up to
`TRAVEL_SLACK`; the largest overrun of the travel is reported as `max_travel_overrun`).
Reported per scenario and mode: episodes, steps, rejected actions, episodes ended by target_lost /
truncated / success, steps with a non-finite or out-of-space observation or the target off the
bench, the largest raw |qvel| and |effort| per joint (before the observation's clip at
`sim.env.OBS_BOUND`), the largest target speed and yaw rate, and any unexpected exception (with
its scenario, mode and seed, so it can be replayed).
"""

from __future__ import annotations

import argparse
import json
import os
import platform as host
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import sim
from corract.data.atomic import write_json
from sim.config import JOINT_NAMES
from sim.geometry import MOUNT_Z, STAGE_X, STAGE_Y

MODES = ("uniform", "bang_bang", "out_of_range", "non_finite")
BANG_BANG_FLIP = 0.2  # per element and step
NON_FINITE_PROB = 0.2  # per step
Z_TOLERANCE = 1e-3  # m: the stage carries the workpiece at MOUNT_Z (planar bench)
# m past a travel end still counted on the bench: PyBullet's joint limit is a soft constraint, a
# carriage hitting its end stop at a few m/s overruns it by mm for a step (`max_travel_overrun`).
TRAVEL_SLACK = 0.01
SMOKE = {"image_height": 48, "image_width": 64}


class ActionSource:
    """Actions of one fuzz mode for one episode (all randomness from `rng`)."""

    def __init__(self, mode: str, low: np.ndarray, high: np.ndarray, rng: np.random.Generator):
        if mode not in MODES:
            raise ValueError(f"unknown fuzz mode {mode!r}; known: {list(MODES)}")
        self.mode, self.rng = mode, rng
        self.low, self.high = low.astype(np.float64), high.astype(np.float64)
        self._bits = rng.random(len(low)) < 0.5  # bang-bang: True = at the high limit

    def finite(self) -> np.ndarray:
        lo, hi, rng = self.low, self.high, self.rng
        if self.mode == "bang_bang":
            self._bits ^= rng.random(len(lo)) < BANG_BANG_FLIP
            a = np.where(self._bits, hi, lo)
        elif self.mode == "out_of_range":
            mid, half = (lo + hi) / 2, (hi - lo) / 2
            a = rng.uniform(mid - 3 * half, mid + 3 * half)
        else:
            a = rng.uniform(lo, hi)
        return a.astype(np.float32)

    def bad(self) -> np.ndarray | None:
        """A non-finite variant of a finite action, at random steps of `non_finite` (else None)."""
        if self.mode != "non_finite" or self.rng.random() >= NON_FINITE_PROB:
            return None
        a = self.finite()
        a[self.rng.integers(len(a))] = self.rng.choice([np.nan, np.inf, -np.inf])
        return a


def travel_overrun(pose: np.ndarray) -> float:
    """How far (m) the workpiece centre is past the stage's travel (0 inside it)."""
    x, y = pose[:2]
    return max(STAGE_X[0] - x, x - STAGE_X[1], STAGE_Y[0] - y, y - STAGE_Y[1], 0.0)


def on_bench(pose: np.ndarray) -> bool:
    """The workpiece (x, y, z, ...) sits on its mount, inside the stage travel (+ slack)."""
    return abs(pose[2] - MOUNT_Z) <= Z_TOLERANCE and travel_overrun(pose) <= TRAVEL_SLACK


def fuzz_episode(env: Any, mode: str, seed: int) -> dict[str, Any]:
    """Run one fuzz episode on `env` (reset with `seed`) and check every observation.

    Raises whatever the env raises, except the ValueError a non-finite action must get (a
    non-finite action that is accepted is a RuntimeError here).
    """
    base = env.unwrapped
    rng = np.random.default_rng([seed, 7])  # the actions' own stream, apart from the env's
    src = ActionSource(mode, env.action_space.low, env.action_space.high, rng)
    out = {**_empty(), "episodes": 1, "first_problem": None}

    def check(obs: dict, info: dict) -> None:
        vec = np.concatenate([obs[k] for k in ("qpos", "qvel", "effort")])
        problems = []
        if not np.isfinite(vec).all():
            out["nonfinite_obs"] += 1
            problems.append("non-finite observation")
        if not env.observation_space.contains(obs):
            out["outside_space"] += 1
            problems.append("observation outside observation_space")
        overrun = travel_overrun(info["target_pose"])
        out["max_travel_overrun"] = max(out["max_travel_overrun"], overrun)
        if not on_bench(info["target_pose"]):
            out["off_bench"] += 1
            problems.append(f"target off the bench at {info['target_pose'][:3].tolist()}")
        if problems and out["first_problem"] is None:
            out["first_problem"] = {"step": int(info["step"]), "what": problems}
        _, qvel, effort = base.platform.joint_state()  # raw, before the observation's clip
        out["max_abs_qvel"] = np.fmax(out["max_abs_qvel"], np.abs(qvel))
        out["max_abs_effort"] = np.fmax(out["max_abs_effort"], np.abs(effort))
        vel = info["target_velocity"]
        out["max_target_speed"] = max(out["max_target_speed"], float(info["target_speed"]))
        out["max_yaw_rate"] = max(out["max_yaw_rate"], abs(float(vel[2])))

    obs, info = env.reset(seed=seed)
    check(obs, info)
    terminated = truncated = False
    while not (terminated or truncated):
        bad = src.bad()
        if bad is not None:
            try:
                env.step(bad)
            except ValueError:
                out["rejected"] += 1
            else:
                raise RuntimeError(f"a non-finite action was accepted: {bad.tolist()}")
        obs, _, terminated, truncated, info = env.step(src.finite())
        out["steps"] += 1
        check(obs, info)
    out["target_lost"] = int(info["target_lost"])
    out["truncated"] = int(truncated)
    out["success"] = int(info["is_success"])
    return out


COUNTS = ("episodes", "steps", "rejected", "target_lost", "truncated", "success")
COUNTS += ("nonfinite_obs", "outside_space", "off_bench")


def _merge(total: dict[str, Any], part: dict[str, Any]) -> None:
    """Add the counts of `part` (an episode or a total) to `total`, keep the maxima."""
    for key in COUNTS:
        total[key] += part[key]
    for key in ("max_abs_qvel", "max_abs_effort"):
        total[key] = np.fmax(total[key], part[key])
    for key in ("max_target_speed", "max_yaw_rate", "max_travel_overrun"):
        total[key] = max(total[key], part[key])


def _empty() -> dict[str, Any]:
    return {
        "episodes": 0,
        "steps": 0,
        "rejected": 0,
        "target_lost": 0,
        "truncated": 0,
        "success": 0,
        "nonfinite_obs": 0,
        "outside_space": 0,
        "off_bench": 0,
        "max_abs_qvel": np.zeros(len(JOINT_NAMES)),
        "max_abs_effort": np.zeros(len(JOINT_NAMES)),
        "max_target_speed": 0.0,
        "max_yaw_rate": 0.0,
        "max_travel_overrun": 0.0,
    }


def _jsonable(total: dict[str, Any]) -> dict[str, Any]:
    out = dict(total)
    for key in ("max_abs_qvel", "max_abs_effort"):
        out[key] = dict(zip(JOINT_NAMES, (float(v) for v in total[key]), strict=True))
    return out


def run_fuzz(
    episodes: int,
    episode_seconds: float,
    seed: int = 0,
    scenarios: list[str] | None = None,
    progress: Callable[[], None] | None = None,
) -> dict[str, Any]:
    """`episodes` fuzz episodes round-robin over scenarios x MODES; the report as a dict."""
    names = scenarios or sim.registered_scenarios()
    combos = [(n, m) for n in names for m in MODES]

    def make(name: str) -> Any:
        return sim.make_env(name, seed=seed, episode_seconds=episode_seconds, **SMOKE)

    envs = {n: make(n) for n in names}
    per = {n: {m: _empty() for m in MODES} for n in names}
    problems, errors = [], []
    t0 = time.perf_counter()
    try:
        for i in range(episodes):
            name, mode = combos[i % len(combos)]
            ep_seed = seed + i
            try:
                ep = fuzz_episode(envs[name], mode, ep_seed)
            except Exception as exc:  # a finding, not a crash of the bench: record and go on
                errors.append(
                    {
                        "scenario": name,
                        "mode": mode,
                        "seed": ep_seed,
                        "error": repr(exc),
                        "traceback": traceback.format_exc(limit=4),
                    }
                )
                envs[name].close()  # whatever state it was left in, go on with a new one
                envs[name] = make(name)
            else:
                _merge(per[name][mode], ep)
                if ep["first_problem"] is not None:
                    problems.append(
                        {"scenario": name, "mode": mode, "seed": ep_seed, **ep["first_problem"]}
                    )
            if progress is not None:
                progress()
    finally:
        for env in envs.values():
            env.close()
    wall = time.perf_counter() - t0
    total = _empty()
    for modes in per.values():
        for part in modes.values():
            _merge(total, part)
    return {
        "settings": {
            "episodes": episodes,
            "episode_seconds": episode_seconds,
            "seed": seed,
            "modes": list(MODES),
            "scenarios": names,
            **SMOKE,
            "bang_bang_flip": BANG_BANG_FLIP,
            "non_finite_prob": NON_FINITE_PROB,
        },
        "total": _jsonable(total),
        "per_scenario": {
            n: {m: _jsonable(t) for m, t in modes.items()} for n, modes in per.items()
        },
        "problems": problems[:50],
        "problem_episodes": len(problems),
        "errors": errors[:50],
        "error_episodes": len(errors),
        "wall_seconds": wall,
        "steps_per_second": total["steps"] / wall if wall > 0 else float("nan"),
        "host": {
            "machine": host.machine(),
            "python": host.python_version(),
            "cpus": os.cpu_count(),
        },
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    from tqdm import tqdm

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="JSON file to write")
    ap.add_argument("--episodes", type=int, default=280, help="episodes over scenarios x modes")
    ap.add_argument(
        "--episode-seconds", type=float, default=6.0, help="episode length (s of sim time)"
    )
    ap.add_argument("--seed", type=int, default=0, help="episode i uses seed + i")
    ap.add_argument("--scenarios", nargs="+", default=None, help="default: every registered one")
    args = ap.parse_args(argv)

    with tqdm(total=args.episodes, desc="fuzz", unit="ep", file=sys.stderr) as bar:
        report = run_fuzz(
            args.episodes, args.episode_seconds, args.seed, args.scenarios, progress=bar.update
        )
    write_json(args.out, report)
    t = report["total"]
    summary = {
        k: t[k]
        for k in ("episodes", "steps", "rejected", "target_lost", "nonfinite_obs", "off_bench")
    }
    summary.update(
        outside_space=t["outside_space"],
        errors=report["error_episodes"],
        max_abs_qvel=max(t["max_abs_qvel"].values()),
        max_abs_effort=max(t["max_abs_effort"].values()),
        max_target_speed=t["max_target_speed"],
        max_travel_overrun=t["max_travel_overrun"],
        wall_seconds=round(report["wall_seconds"], 1),
    )
    print(json.dumps(summary, indent=2))
    return report


if __name__ == "__main__":
    main()
