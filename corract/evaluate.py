"""Closed-loop evaluation: seeded episodes of one policy on one scenario, over worker processes.

`evaluate(spec)` runs every (cell, seed) episode of an `EvalSpec` (each in its own env reset,
so results do not depend on which worker ran it or on the worker count: every worker, this
process or a spawned one, uses one torch thread and the episode seed fixes the env and DP's
sampling noise) and returns one row per episode plus the traces of the first `keep_traces`
episodes (chunks, efforts, reaction torque) for the figures. `summarize(rows)` gives the rates
with 95% Wilson intervals and the means that DVC reads as metrics. The loop and the latency
model are `corract.rollout`'s.
"""

from __future__ import annotations

import functools
import hashlib
import multiprocessing as mp
import os
import queue
import threading
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from corract.config import InferenceConfig
from corract.metrics import cluster_divergence, tool_points, wilson_interval
from corract.spacecraft import SpacecraftConfig
from sim.platform import ARM_JOINTS

TORQUE_WINDOW_S = 2.0  # efforts kept this long before and after the first grasp


@dataclass(frozen=True)
class EvalSpec:
    """What to evaluate; picklable, so it travels to the worker processes."""

    policy: str  # a registered policy name, or "expert"
    checkpoint: str | None  # policy file (None for the expert)
    scenario: str
    cells: tuple[int | None, ...]  # (None,) for a scenario without a grid
    seeds: tuple[int, ...]
    sim: Any  # SimConfig
    gap: int  # data.pair_gap the policy was trained with
    latency_ms: float
    spacecraft: SpacecraftConfig = field(default_factory=SpacecraftConfig)
    keep_traces: int = 3  # episodes whose traces (chunks, torques) are returned
    record: int = 1  # episodes whose camera frames are returned (videos)
    # execution settings (params' `inference`); None: the ones stored in the policy file
    inference: InferenceConfig | None = None
    # the scripted expert's settings (sim.expert.ExpertSettings) when policy is "expert": the
    # same fin rule and brake as the demonstrations (`corract.data.record.expert_settings`);
    # None: its defaults
    expert: Any = None

    def episodes(self) -> list[tuple[int, int | None, int]]:
        """(index, cell, seed) of every episode, cells outermost."""
        pairs = [(c, s) for c in self.cells for s in self.seeds]
        return [(i, c, s) for i, (c, s) in enumerate(pairs)]


@functools.lru_cache(maxsize=8)  # once per worker, not once per episode (checkpoints are large)
def file_hash(path: str | Path | None) -> str:
    """First 16 hex digits of a file's sha256 ("" for none)."""
    if path is None:
        return ""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:16]


# ---------------------------------------------------------------------- one worker
_WORKER: dict[str, Any] = {}


def _init_worker(spec: EvalSpec) -> None:
    """Build the env, the chunk source and the spacecraft model once per process."""
    import torch

    import sim
    from corract.rollout import Executor, ExpertSource, PolicySource, latency_steps
    from corract.spacecraft import ArmModel

    torch.set_num_threads(1)  # the same arithmetic in every worker, whatever their number
    env = sim.make_env(spec.scenario, config=spec.sim)
    dt = spec.sim.control_dt
    if spec.policy == "expert":
        source: Any = ExpertSource(env, spec.expert)
        executor = Executor(latency=latency_steps(spec.latency_ms, dt), aggregate=True)
    else:
        from corract.policies.io import load_policy

        policy = load_policy(spec.checkpoint)
        check_compatible(policy, spec)
        if spec.inference is not None:
            policy.set_inference(spec.inference)
        source = PolicySource(policy, spec.gap)
        inf = policy.inference
        aggregate, steps = policy.execution
        executor = Executor(
            latency=latency_steps(spec.latency_ms, dt),
            aggregate=aggregate,
            n_action_steps=steps,
            agg_k=inf.agg_k,
            agg_convention=inf.agg_convention,
        )
    from sim.geometry import ARM_URDF

    _WORKER.update(
        spec=spec,
        env=env,
        source=source,
        executor=executor,
        model=ArmModel.from_urdf(ARM_URDF),
    )


def bench_mismatch(features: Any, cfg: Any) -> str | None:
    """Why the bench (SimConfig `cfg`) cannot run a policy with these features, or None: it must
    render the policy's image size and cameras at its rate, and drive its state/action dims (the
    arm's joints). A policy trained on a foreign store (a real robot's cameras, 14 dims) cannot."""
    from sim.config import JOINT_NAMES

    f = features
    if (cfg.image_height, cfg.image_width) != (f.image_height, f.image_width):
        return (
            f"it was trained on {f.image_height}x{f.image_width} images but the bench renders "
            f"{cfg.image_height}x{cfg.image_width} (sim.image_height/width); evaluate with the "
            "profile it was trained with"
        )
    if abs(cfg.control_hz - f.fps) > 1e-6:
        return f"it was trained at {f.fps:g} Hz but the bench runs at {cfg.control_hz} Hz"
    missing = [c for c in f.cameras if c not in cfg.cameras]
    if missing:
        return f"the bench has no camera(s) {missing} (its cameras: {list(cfg.cameras)})"
    if (f.state_dim, f.action_dim) != (len(JOINT_NAMES), len(JOINT_NAMES)):
        return (
            f"its state/action dims are {f.state_dim}/{f.action_dim}; the bench's arm has "
            f"{len(JOINT_NAMES)} ({', '.join(JOINT_NAMES)})"
        )
    return None


def check_compatible(policy: Any, spec: EvalSpec) -> None:
    """The bench must render what the policy was trained on (size, rate, cameras) and drive its
    dims; a clear error otherwise."""
    why = bench_mismatch(policy.features, spec.sim)
    if why is not None:
        raise ValueError(f"{spec.checkpoint}: policy {policy.name} cannot run on the bench: {why}")


def _episode(task: tuple[int, int | None, int]) -> dict[str, Any]:
    from corract.rollout import run_episode

    index, cell, seed = task
    w = _WORKER
    spec, env = w["spec"], w["env"]
    record = index < spec.record
    trace = run_episode(env, w["source"], w["executor"], seed, cell=cell, record=record)
    row, extra = episode_row(spec, trace, w["model"], cell, seed)
    ex = w["executor"]  # how chunks were executed (params' inference, or DP's own queue)
    row.update(
        temporal_agg=bool(ex.aggregate),
        agg_k=float(ex.agg_k) if ex.aggregate else float("nan"),
        n_action_steps=1 if ex.aggregate else int(ex.n_action_steps),
    )
    keep = index < spec.keep_traces
    return {
        "index": index,
        "pid": os.getpid(),  # which worker ran it (not part of the row: rows never depend on it)
        "row": row,
        "trace": extra if keep else None,
        "frames": trace.frames if index < spec.record else [],
    }


def episode_row(
    spec: EvalSpec, trace: Any, model: Any, cell: int | None, seed: int
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The episode's row and its kept traces (see the module docstring)."""
    from corract.rollout import latency_steps
    from corract.spacecraft import reaction_torque
    from sim.config import JOINT_NAMES

    cfg, info = spec.sim, trace.info
    dt = cfg.control_dt
    lo, hi = (np.array(b) for b in action_bounds())
    targets = np.vstack([trace.qpos[0], np.clip(np.array(trace.actions), lo, hi)])  # (T+1, 7)
    craft = spec.spacecraft
    tau = reaction_torque(model, targets[:, :6], dt, ARM_JOINTS, craft.joints, craft.base_mass)
    alpha = np.zeros((len(targets), 6))
    if len(targets) >= 3:
        alpha[1:-1] = (targets[2:, :6] - 2 * targets[1:-1, :6] + targets[:-2, :6]) / dt**2
    grasped = np.array(trace.grasped, bool)
    first = int(np.argmax(grasped)) if grasped.any() else None
    stopped = bool(info["grasped"] and info["target_speed"] < cfg.rest_speed)
    # the episode ends in a rest of the last n steps (grasped, below rest speed): time from the
    # first grasp to that rest's first step; the expert brakes for ExpertSettings.brake_seconds
    n_rest = round(float(info["at_rest_seconds"]) / dt)
    settle = (trace.steps - n_rest - first) * dt if stopped and first is not None else np.nan
    joint_chunks = [(t, c[:, :6]) for t, c in trace.chunks]
    div_q, _ = cluster_divergence(joint_chunks, trace.steps)
    ee_chunks = [(t, tool_points(c)) for t, c in joint_chunks] if len(trace.chunks) else []
    div_ee, per_step_ee = cluster_divergence(ee_chunks, trace.steps)
    row: dict[str, Any] = {
        "policy": spec.policy,
        "checkpoint_hash": file_hash(spec.checkpoint),
        "scenario": spec.scenario,
        "cell": -1 if cell is None else int(cell),
        "seed": int(seed),
        "success": bool(info["is_success"]),
        "relaxed_success": bool(info["relaxed_success"]),
        "grasped": bool(info["grasped"]),
        "ever_grasped": bool(grasped.any()),
        "stopped": stopped,
        "target_lost": bool(info["target_lost"]),
        "time_to_grasp": float((first + 1) * dt) if first is not None else float("nan"),
        "time_to_rest": float(settle),
        "episode_seconds": float(trace.steps * dt),
        "control_hz": float(cfg.control_hz),
        "divergence_joint": div_q,
        "divergence_ee": div_ee,
        "latency_ms": float(spec.latency_ms),
        "latency_steps": latency_steps(spec.latency_ms, dt),
        "wall_seconds": float(trace.wall_seconds),
        "chunks": len(trace.chunks),
    }
    for j in JOINT_NAMES[:6]:
        row[f"masd_{j}"] = float(info["masd"][j])
        row[f"rms_jerk_{j}"] = float(info["rms_jerk"][j])
    for k, joint in enumerate(craft.joints):
        j = f"j{ARM_JOINTS.index(joint) + 1}"
        row[f"peak_alpha_{j}"] = float(np.abs(alpha[:, ARM_JOINTS.index(joint)]).max())
        row[f"peak_torque_{j}"] = float(np.abs(tau[:, k]).max())
    row["wheel_saturated"] = bool(np.abs(tau).max() > craft.wheel_torque)
    extra = {
        "targets": targets.astype(np.float32),
        "qpos": np.array(trace.qpos, np.float32),
        "effort": np.array(trace.effort, np.float32),
        "reaction_torque": tau.astype(np.float32),
        "chunk_t": np.array([t for t, _ in trace.chunks], np.int64),
        "chunks": np.array([c for _, c in trace.chunks], np.float32)
        if trace.chunks and len({len(c) for _, c in trace.chunks}) == 1
        else np.zeros((0, 0, 0), np.float32),
        "divergence_ee_per_step": per_step_ee.astype(np.float32),
        "grasp_step": -1 if first is None else first + 1,
    }
    if first is not None:  # joint efforts around the gripper's closure
        w = round(TORQUE_WINDOW_S / dt)
        a, b = max(0, first + 1 - w), min(len(trace.effort), first + 1 + w + 1)
        extra["closure_effort"] = np.array(trace.effort[a:b], np.float32)
        extra["closure_t"] = (np.arange(a, b) - (first + 1)) * dt
    return row, extra


def action_bounds() -> tuple[list[float], list[float]]:
    """The action bounds the bench clips to (joint limits, gripper 0 .. stroke)."""
    from sim.piper import GRIPPER_STROKE, JOINT_LOWER, JOINT_UPPER

    return [*JOINT_LOWER, 0.0], [*JOINT_UPPER, GRIPPER_STROKE]


# ---------------------------------------------------------------------- many workers
def evaluate(
    spec: EvalSpec, workers: int = 2, progress: Callable[[dict[str, Any]], None] | None = None
) -> list[dict[str, Any]]:
    """Run every episode of `spec`; results in episode order, whatever the worker count.

    With `workers` = n > 1 this process is one of the n workers (in a thread) and n - 1 are
    spawned. Measured on 2 cores (`bench/eval_throughput.py`): a spawned worker takes 2.8 s to
    import torch and PyBullet and build its env, against 0.5 s here where torch is loaded.
    Running episodes here covers that start-up. Each worker holds one episode at a time and
    takes the next when it is done, so the work balances as the episodes' lengths vary.
    """
    tasks = spec.episodes()
    n = min(workers, len(tasks))
    if n <= 1:
        _init_worker(spec)
        try:
            out = []
            for task in tasks:
                out.append(_episode(task))
                if progress is not None:
                    progress(out[-1])
            return out
        finally:
            _close_worker()
    todo = iter(tasks)
    lock = threading.Lock()
    stop = threading.Event()  # set when the caller leaves: no episode starts after that

    def take() -> tuple[int, int | None, int] | None:
        with lock:
            return None if stop.is_set() else next(todo, None)

    done: queue.Queue = queue.Queue()  # (source, result or exception); source "here" or "pool"

    def here() -> None:
        try:
            _init_worker(spec)
            while (task := take()) is not None:
                done.put(("here", _episode(task)))
        except BaseException as exc:  # re-raised by the caller's thread below
            done.put(("here", exc))
        finally:
            _close_worker()
            done.put(("here", None))

    ctx = mp.get_context("spawn")  # PyBullet and torch state never cross a fork
    out: list[dict[str, Any]] = []
    # concurrent.futures, not multiprocessing.Pool: a worker that dies (killed, out of memory)
    # fails its episode with BrokenProcessPool, where Pool would wait for it for ever
    with ProcessPoolExecutor(
        n - 1, mp_context=ctx, initializer=_init_worker, initargs=(spec,)
    ) as pool:

        def submit() -> None:
            task = take()
            if task is not None:
                pool.submit(_episode, task).add_done_callback(functools.partial(_put_outcome, done))

        for _ in range(n - 1):  # one episode per spawned worker at a time
            submit()
        thread = threading.Thread(target=here, name="corract-eval", daemon=True)
        thread.start()
        try:
            while len(out) < len(tasks):
                source, result = done.get()
                if isinstance(result, BaseException):
                    raise result
                if result is None:  # this process's thread has finished its share
                    continue
                if source == "pool":
                    submit()
                out.append(result)
                if progress is not None:
                    progress(result)
        finally:
            stop.set()  # on an error, the thread ends after its current episode
            thread.join()
            pool.shutdown(wait=True, cancel_futures=True)
    return sorted(out, key=lambda r: r["index"])


def _put_outcome(q: queue.Queue, future: Future) -> None:
    """A spawned worker's episode: its result, or the exception it raised (or its death)."""
    if future.cancelled():  # left over when the caller stopped on an error
        return
    exc = future.exception()
    q.put(("pool", exc if exc is not None else future.result()))


def _close_worker() -> None:
    env = _WORKER.pop("env", None)
    if env is not None:
        env.close()
    _WORKER.clear()


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Rates with 95% Wilson intervals and means over episodes (the DVC metrics)."""
    if not rows:
        raise ValueError("no episodes to summarize")
    n = len(rows)
    out: dict[str, Any] = {"episodes": n}
    for key in ("success", "relaxed_success", "ever_grasped", "stopped", "wheel_saturated"):
        k = sum(bool(r[key]) for r in rows)
        lo, hi = wilson_interval(k, n)
        out[f"{key}_rate"] = k / n
        out[f"{key}_ci95"] = [lo, hi]
    for key in rows[0]:
        if key.startswith(("masd_", "rms_jerk_", "peak_", "divergence_")) or key in (
            "time_to_grasp",
            "time_to_rest",
            "episode_seconds",
        ):
            vals = np.array([r[key] for r in rows], float)
            vals = vals[np.isfinite(vals)]
            out[f"mean_{key}"] = float(vals.mean()) if len(vals) else None
    masd = [out[f"mean_masd_j{i}"] for i in range(1, 7)]
    jerk = [out[f"mean_rms_jerk_j{i}"] for i in range(1, 7)]
    out["mean_masd_all_joints"] = float(np.mean(masd))
    out["mean_rms_jerk_all_joints"] = float(np.mean(jerk))
    out["control_hz"] = rows[0]["control_hz"]
    out["latency_ms"] = rows[0]["latency_ms"]
    out["latency_steps"] = rows[0]["latency_steps"]
    wall = sum(r["wall_seconds"] for r in rows)
    out["episodes_per_second_per_worker"] = n / wall if wall > 0 else None
    cells = sorted({r["cell"] for r in rows})
    if cells != [-1]:
        out["cells"] = {
            str(c): sum(r["success"] for r in rows if r["cell"] == c)
            / max(1, sum(r["cell"] == c for r in rows))
            for c in cells
        }
    return out
