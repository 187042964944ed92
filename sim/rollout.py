"""Run scripted episodes on the bench: one episode loop, metrics, and mp4 videos of the views.

`run_episode(env, agent)` is the reusable loop (the learning side's evaluation reuses it with any
agent that has `reset(obs, info, seed=None)` and `act(obs, info) -> (7,)`). `run_rollouts` runs a
batch of seeded episodes with a progress bar and `summarize` turns the results into the JSON the
CLI prints. MASD and RMS jerk are the env's own (`info["masd"]`, `info["rms_jerk"]`, computed by
`sim.task` from the executed joint targets); nothing here recomputes them. Both are taken at the
control rate, which every row carries as `control_hz`: MASD of the same per-step jitter grows with
the rate squared (see `sim.task`), so values are only comparable at the same `control_hz`.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from corract.data.atomic import atomic_file
from sim.config import CAMERA_NAMES, JOINT_NAMES

METRIC_JOINTS: tuple[str, ...] = JOINT_NAMES[:6]


class Agent(Protocol):
    def reset(self, obs: dict, info: dict, seed: int | None = None) -> None: ...

    def act(self, obs: dict, info: dict) -> np.ndarray: ...


@dataclass
class EpisodeResult:
    """What one episode produced. `frames` holds the side-by-side views when recorded.

    `cell` is the grid cell the episode ran (None outside grid scenarios); `masd` (rad/s^2, per
    joint) and `rms_jerk` (rad/s^3) are over the executed targets sampled at `control_hz`.
    """

    seed: int | None
    cell: int | None
    steps: int
    sim_seconds: float
    wall_seconds: float
    success: bool
    relaxed_success: bool
    grasped: bool
    terminated: bool
    control_hz: float
    masd: dict[str, float]
    rms_jerk: dict[str, float]
    final_target_speed: float
    frames: list[np.ndarray] = field(default_factory=list, repr=False)

    def row(self) -> dict[str, Any]:
        """JSON-ready per-episode row (no frames)."""
        out = asdict(self)
        out.pop("frames")
        return out


def side_by_side(images: dict[str, np.ndarray]) -> np.ndarray:
    """The views in CAMERA_NAMES order, concatenated along the width: (H, n*W, 3) uint8."""
    views = [images[name] for name in CAMERA_NAMES if name in images]
    if not views:
        raise ValueError(f"observation has no camera images; expected some of {CAMERA_NAMES}")
    return np.concatenate(views, axis=1)  # (H, n*W, 3)


def _metric_dict(value: Any, what: str) -> dict[str, float]:
    if not isinstance(value, dict) or set(METRIC_JOINTS) - set(value):
        raise ValueError(f"info[{what!r}] must be a dict with keys {METRIC_JOINTS}, got {value!r}")
    return {j: float(value[j]) for j in METRIC_JOINTS}


def run_episode(
    env: Any,
    agent: Agent,
    seed: int | None = None,
    *,
    record: bool = False,
    max_steps: int | None = None,
) -> EpisodeResult:
    """Reset `env` with `seed`, let `agent` act until the episode ends, collect the metrics.

    Args:
        env: a bench env (`sim.make_env(...)`).
        agent: any object with `reset(obs, info, seed)` and `act(obs, info)`.
        seed: episode seed, passed to both the env and the agent.
        record: keep the side-by-side camera frames (reset frame included) in `frames`.
        max_steps: stop early after this many steps (default: the env's own time limit).
    """
    t0 = time.perf_counter()
    obs, info = env.reset(seed=seed)
    agent.reset(obs, info, seed=seed)
    frames = [side_by_side(obs["images"])] if record else []
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated):
        action = agent.act(obs, info)
        obs, _reward, terminated, truncated, info = env.step(action)
        steps += 1
        if record:
            frames.append(side_by_side(obs["images"]))
        if max_steps is not None and steps >= max_steps:
            break
    return EpisodeResult(
        seed=seed,
        cell=None if info.get("cell") is None else int(info["cell"]),
        steps=steps,
        sim_seconds=float(info.get("time", np.nan)),
        wall_seconds=time.perf_counter() - t0,
        success=bool(info["is_success"]),
        relaxed_success=bool(info["relaxed_success"]),
        grasped=bool(info["grasped"]),
        terminated=bool(terminated),
        control_hz=float(env.unwrapped.config.control_hz),
        masd=_metric_dict(info["masd"], "masd"),
        rms_jerk=_metric_dict(info["rms_jerk"], "rms_jerk"),
        final_target_speed=float(info["target_speed"]),
        frames=frames,
    )


def write_video(path: str | os.PathLike, frames: Sequence[np.ndarray], fps: float) -> Path:
    """Write `frames` (each (H, W, 3) uint8, same size) to an mp4, atomically (temp + rename)."""
    import imageio.v2 as imageio

    path = Path(path)
    if not frames:
        raise ValueError(f"{path}: no frames to write")
    if path.suffix.lower() != ".mp4":
        raise ValueError(f"{path}: video path must end in .mp4")
    path.parent.mkdir(parents=True, exist_ok=True)
    # macro_block_size=1 keeps the exact frame size (all our sizes are even, as yuv420p needs)
    with (
        atomic_file(path, keep_suffix=True) as tmp,
        imageio.get_writer(tmp, fps=fps, codec="libx264", macro_block_size=1) as writer,
    ):
        for frame in frames:
            writer.append_data(np.ascontiguousarray(frame))
    return path


def run_rollouts(
    make_env: Callable[[int], Any],
    make_agent: Callable[[Any, int], Agent],
    seeds: Sequence[int],
    *,
    record: str = "none",
    progress: Callable[[EpisodeResult], None] | None = None,
) -> list[EpisodeResult]:
    """Run one episode per seed; `record` is "none", "first" or "all" (frames kept).

    `make_env(seed)` builds the env (built once and reused: reset re-seeds it), `make_agent(env,
    seed)` the agent for an episode; `progress` is called after every episode.
    """
    if record not in ("none", "first", "all"):
        raise ValueError(f"record must be 'none', 'first' or 'all', got {record!r}")
    results: list[EpisodeResult] = []
    env = None
    try:
        for i, seed in enumerate(seeds):
            if env is None:
                env = make_env(seed)
            agent = make_agent(env, seed)
            keep = record == "all" or (record == "first" and i == 0)
            results.append(run_episode(env, agent, seed, record=keep))
            if progress is not None:
                progress(results[-1])
    finally:
        if env is not None:
            env.close()
    return results


def summarize(results: Sequence[EpisodeResult], *, rows: bool = True) -> dict[str, Any]:
    """The rollout JSON: rates, MASD / RMS jerk (mean over episodes per joint), throughput.

    Raises:
        ValueError: no results, or results at different control rates (their MASD and jerk are
            on different scales, a mean of them means nothing).
    """
    if not results:
        raise ValueError("no episodes to summarize")
    rates = sorted({r.control_hz for r in results})
    if len(rates) > 1:
        raise ValueError(f"episodes at different control rates {rates} Hz: MASD not comparable")
    n = len(results)
    steps = sum(r.steps for r in results)
    wall = sum(r.wall_seconds for r in results)
    out: dict[str, Any] = {
        "episodes": n,
        "success_rate": sum(r.success for r in results) / n,
        "relaxed_success_rate": sum(r.relaxed_success for r in results) / n,
        "grasp_rate": sum(r.grasped for r in results) / n,
        "control_hz": rates[0],  # the rate MASD and RMS jerk are measured at
        "masd": {j: float(np.mean([r.masd[j] for r in results])) for j in METRIC_JOINTS},
        "rms_jerk": {j: float(np.mean([r.rms_jerk[j] for r in results])) for j in METRIC_JOINTS},
        "masd_max": {j: float(np.max([r.masd[j] for r in results])) for j in METRIC_JOINTS},
        "mean_episode_seconds": float(np.mean([r.sim_seconds for r in results])),
        "steps": steps,
        "steps_per_second": steps / wall if wall > 0 else float("nan"),
    }
    if rows:
        out["per_episode"] = [r.row() for r in results]
    return out
