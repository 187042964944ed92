"""Record demonstrations: the scripted expert in the simulator, one ACT-layout HDF5 file each.

Determinism: episode i (0-based attempt number) always runs with seed `seed + i` and is written as
`episode_{i:06d}.hdf5`, whichever worker runs it and however many workers there are. A failed
episode is dropped (unless keep_failed) and leaves a gap in the numbering, so a file's name always
tells its seed; `record_summary.json` lists every attempt (seed, success, kept). The folder is
built under a temporary name and renamed into place when every episode is done.

Noise injection (DART, Laskey et al. 2017; `data.record_noise`): the arm executes the expert's
joint targets plus a smooth random perturbation (`JointNoise`: low-pass filtered white noise per
arm joint, stationary std `noise.std` rad, time constant `noise.tau` s, from the episode seed),
while the file stores the expert's clean targets as the actions. The expert re-plans from the
target's state, never from the arm's, so its clean target at a perturbed state is the way back: the
demonstrations then show how to recover from the small errors a learned policy makes, which plain
demonstrations never visit. The perturbation stops growing once the expert starts closing the
gripper (or the target is grasped) and decays over `noise.release_tau` (null: `tau`), so the arm
is back on the expert's path before the fingers touch. The gripper is never perturbed.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import multiprocessing as mp
import os
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm import tqdm

from corract.config import DataConfig, NoiseConfig
from corract.data.atomic import atomic_dir
from corract.data.episode import episode_name, write_episode
from sim.config import JOINT_NAMES, SimConfig

if TYPE_CHECKING:
    from sim.expert import ExpertSettings

log = logging.getLogger(__name__)

SUMMARY_NAME = "record_summary.json"


@dataclass(frozen=True)
class EpisodeTask:
    index: int
    seed: int
    scenario: str
    config: SimConfig
    folder: str
    keep_failed: bool
    noise: NoiseConfig
    expert: ExpertSettings | None = None  # None: its defaults


class JointNoise:
    """Smooth random perturbation of the arm's joint targets (DART), per episode seed.

    White noise through two cascaded first-order low-pass filters with time constant `tau`
    (a critically damped second-order process), scaled to the stationary std `std`. One filter
    (an Ornstein-Uhlenbeck process) is not enough: its increments grow like sqrt(dt), so at 10 Hz
    its second differences alone exceed the MASD limits, and every perturbed demonstration would
    fail the strict criterion. The cascade's mean |second difference| / dt^2 is about
    2 std (dt / tau)^1.5 / dt^2 (0.03 rad/s^2 at std 0.01 rad, tau 2 s, 10 Hz).
    """

    def __init__(self, noise: NoiseConfig, dims: int, dt: float, seed: int) -> None:
        self.dims = dims
        a = float(np.exp(-dt / noise.tau))
        self.a = a
        self.a_release = float(np.exp(-dt / (noise.release_tau or noise.tau)))
        # impulse response (1 - a)^2 (n + 1) a^n: sum of squares (1-a)^4 (1+a^2) / (1-a^2)^3
        gain = (1 - a) ** 4 * (1 + a * a) / (1 - a * a) ** 3
        self.scale = noise.std / np.sqrt(gain)
        self.rng = np.random.default_rng([seed, 0xDA27])  # independent of the expert's draws
        self.first = np.zeros(dims)
        self.value = np.zeros(dims)

    def step(self, grow: bool) -> np.ndarray:
        """The next perturbation (dims,): it starts at 0; once `grow` is False it only decays,
        with time constant `release_tau`."""
        fresh = self.rng.standard_normal(self.dims)  # drawn every step: the stream stays aligned
        drive = self.scale * fresh if grow else np.zeros(self.dims)
        a = self.a if grow else self.a_release
        self.first = a * self.first + (1 - a) * drive
        self.value = a * self.value + (1 - a) * self.first
        return self.value


def run_expert_episode(
    scenario: str,
    seed: int,
    config: SimConfig,
    noise: NoiseConfig | None = None,
    expert: Any = None,
) -> dict[str, Any]:
    """One expert episode in a fresh env: per-step observations and actions as arrays.

    With `noise` (std > 0) the env executes the expert's joint targets plus `JointNoise`; the
    returned actions are always the expert's own. `expert`: the expert's `ExpertSettings`
    (which fin it takes, ...; None: the defaults).

    Returns a dict with qpos/qvel/effort/action (T, D), images {cam: (T, H, W, 3)}, success,
    relaxed_success, the scenario spec and `perturbation` (T, joints), zero without noise.
    """
    import sim
    from sim.expert import ScriptedExpert

    env = sim.make_env(scenario, seed=seed, config=config)
    try:
        obs, info = env.reset(seed=seed)
        expert = ScriptedExpert.from_env(env, seed, expert)  # the env's config, gripper range
        expert.reset(obs, info, seed=seed)
        steps: dict[str, list[np.ndarray]] = {"qpos": [], "qvel": [], "effort": [], "action": []}
        frames: dict[str, list[np.ndarray]] = {cam: [] for cam in config.cameras}
        arm = len(JOINT_NAMES) - 1  # the action is the arm's joints, then the gripper
        jitter = JointNoise(noise, arm, config.control_dt, seed) if noise and noise.std else None
        opening = float(expert.gripper_open) - 1e-4  # below it: the expert is closing
        releasing, pushes = False, []
        while True:
            action = np.asarray(expert.act(obs, info), dtype=np.float32)
            for key in ("qpos", "qvel", "effort"):
                steps[key].append(np.asarray(obs[key], dtype=np.float32))
            steps["action"].append(action)
            for cam in config.cameras:
                frames[cam].append(np.asarray(obs["images"][cam], dtype=np.uint8))
            executed = action
            # the perturbation stops growing once the expert starts closing the gripper: its
            # targets after the grasp assume the nominal grasp pose, so an arm still perturbed
            # at contact grasps off-pose and then strains against the expert's targets (20 mrad
            # at rest with the release at the grasp; results/velocity/README.md)
            releasing = releasing or bool(info.get("grasped", False)) or action[arm] < opening
            if jitter is not None:
                push = jitter.step(grow=not releasing)
                executed = action.copy()
                executed[:arm] = np.clip(
                    action[:arm] + push, env.action_space.low[:arm], env.action_space.high[:arm]
                )
                pushes.append(push.astype(np.float32))
            obs, _, terminated, truncated, info = env.step(executed)
            if terminated or truncated:
                break
        spec = env.unwrapped.scenario_spec()
    finally:
        env.close()
    out: dict[str, Any] = {k: np.stack(v) for k, v in steps.items()}  # (T, D)
    out["images"] = {cam: np.stack(v) for cam, v in frames.items()}  # (T, H, W, 3)
    out["success"] = bool(info.get("is_success", False))
    out["relaxed_success"] = bool(info.get("relaxed_success", False))
    out["scenario"] = spec
    n = len(out["action"])
    out["perturbation"] = np.stack(pushes) if pushes else np.zeros((n, 0), np.float32)
    return out


def _record_one(task: EpisodeTask) -> dict[str, Any]:
    """Worker body: run episode `task.index` and write its file when kept."""
    t0 = time.perf_counter()
    ep = run_expert_episode(task.scenario, task.seed, task.config, task.noise, task.expert)
    kept = ep["success"] or task.keep_failed
    if kept:
        write_episode(
            Path(task.folder) / episode_name(task.index),
            qpos=ep["qpos"],
            qvel=ep["qvel"],
            effort=ep["effort"],
            action=ep["action"],
            images=ep["images"],
            fps=task.config.control_hz,
            sim=True,
            scenario=ep["scenario"],
            seed=task.seed,
            success=ep["success"],
            relaxed_success=ep["relaxed_success"],
            joint_names=JOINT_NAMES[: ep["qpos"].shape[1]],
        )
    return {
        "index": task.index,
        "seed": task.seed,
        "file": episode_name(task.index) if kept else None,
        "success": ep["success"],
        "relaxed_success": ep["relaxed_success"],
        "frames": len(ep["action"]),
        "kept": kept,
        "perturbation_rms": float(np.sqrt(np.mean(ep["perturbation"] ** 2)))
        if ep["perturbation"].size
        else 0.0,
        "seconds": time.perf_counter() - t0,
    }


def expert_settings(data: DataConfig) -> ExpertSettings:
    """The scripted expert the demonstrations are recorded with (params' `data.expert_*`), also
    the one `corract eval --policy expert` and `sim rollout` run."""
    from sim.expert import ExpertSettings

    return ExpertSettings(
        feature_choice=data.expert_feature, brake_seconds=data.expert_brake_seconds
    )


def record(
    out: str | os.PathLike,
    episodes: int,
    seed: int,
    scenario: str,
    config: SimConfig,
    workers: int = 2,
    keep_failed: bool = False,
    progress: bool = True,
    episode_seconds: float | None = None,
    noise: NoiseConfig | None = None,
    expert: ExpertSettings | None = None,
    hold_seconds: float | None = None,
) -> dict[str, Any]:
    """Record `episodes` expert attempts into the folder `out` (replaced atomically).

    Args:
        out: destination folder of `episode_{i:06d}.hdf5` files.
        episodes: number of attempts; episode i uses seed `seed + i`.
        seed: base seed.
        scenario: scenario name (the simulator's registry).
        config: simulator settings (cameras, image size, rates).
        workers: parallel processes (spawned; 1 runs in this process).
        keep_failed: keep episodes where the expert failed (dropped by default).
        progress: show a progress bar.
        episode_seconds: override of `config.episode_seconds` (smoke runs).
        noise: DART noise on the executed joint targets (`data.record_noise`; none by default).
        expert: the scripted expert's settings (`expert_settings`: its fin rule and brake);
            None: its defaults.
        hold_seconds: how long an episode goes on once the held target is at rest
            (`data.record_hold_seconds`; None: `config.rest_hold_seconds`). The expert holds
            still meanwhile, so these frames supervise holding; success is judged over this hold.

    Returns:
        The summary also written to `out/record_summary.json` (attempts, kept, dropped, per-episode
        rows) plus the wall time in seconds (`seconds`, not written: the folder stays
        deterministic).
    """
    if episodes < 1 or workers < 1:
        raise ValueError(f"episodes and workers must be at least 1, got {episodes}, {workers}")
    from sim.expert import ExpertSettings  # lazily: importing this module stays free of pybullet

    expert = expert or ExpertSettings()
    if episode_seconds is not None:
        config = replace(config, episode_seconds=episode_seconds)
    if hold_seconds is not None:
        config = replace(config, rest_hold_seconds=float(hold_seconds))
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    with atomic_dir(out) as tmp:
        tasks = [
            EpisodeTask(
                i,
                seed + i,
                scenario,
                config,
                str(tmp),
                keep_failed,
                noise or NoiseConfig(),
                expert,
            )
            for i in range(episodes)
        ]
        bar = tqdm(total=episodes, desc=f"record {scenario}", disable=not progress)
        if workers == 1:
            for task in tasks:
                rows.append(_record_one(task))
                bar.update()
        else:
            # spawn: pybullet and rendering state must not be inherited from a forked parent
            with mp.get_context("spawn").Pool(min(workers, episodes)) as pool:
                for row in pool.imap_unordered(_record_one, tasks):
                    rows.append(row)
                    bar.update()
        bar.close()
        rows.sort(key=lambda r: r["index"])
        summary = {
            "scenario": scenario,
            "seed": seed,
            "attempts": episodes,
            "kept": sum(r["kept"] for r in rows),
            "succeeded": sum(r["success"] for r in rows),
            "dropped": [r["index"] for r in rows if not r["kept"]],
            "frames": sum(r["frames"] for r in rows if r["kept"]),
            "keep_failed": keep_failed,
            "noise": dataclasses.asdict(noise or NoiseConfig()),
            "expert_feature": expert.feature_choice,
            "expert_brake_seconds": expert.brake_seconds,
            "rest_hold_seconds": config.rest_hold_seconds,
            "episodes": [{k: v for k, v in r.items() if k != "seconds"} for r in rows],
        }
        (tmp / SUMMARY_NAME).write_text(json.dumps(summary, indent=2) + "\n")
        if summary["kept"] == 0:
            raise RuntimeError(
                f"record: all {episodes} expert episodes of {scenario!r} failed; nothing to keep "
                "(pass --keep-failed to keep them)"
            )
    summary["seconds"] = time.perf_counter() - t0
    log.info(
        "record: %d/%d episodes succeeded, %d kept, %d dropped (failed), %d frames, %.1f s -> %s",
        summary["succeeded"],
        episodes,
        summary["kept"],
        len(summary["dropped"]),
        summary["frames"],
        summary["seconds"],
        out,
    )
    return summary
