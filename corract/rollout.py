"""Closed-loop rollouts of any policy on the bench, with a model of inference latency.

The loop (`run_episode`) is the same for every policy; what differs is the chunk source:
- `PolicySource` wraps a trained `Policy`. It sees the observation only, never `info`: the
  previous frame is the observation `gap` control steps earlier, edge-padded at the episode start
  (frame 0 stands in for t < gap) exactly as the frame-pair cache pads training samples
  (`corract.data.pairs.pair_indices`).
- `ExpertSource` wraps the scripted expert, which reads the privileged `info` (it is the only
  source that does; `wants_info`), and predicts one action per step.

Latency (diffusion_policy's real-robot convention): simulated time runs on while a policy
thinks. A chunk predicted from the observation of step t becomes available at step t + L, with
L = ceil(latency / control period), and L = 0 when the latency fits within one period (as in
ACT's own evaluation). One inference runs at a time: under temporal aggregation the next query
is at t + max(L, 1); otherwise at t + max(L, m - L), m = n_action_steps, so that the next chunk
arrives as the current queue runs out (diffusion_policy's real-robot loop overlaps inference with
execution), never while an inference still runs. The action executed at step s:
- temporal aggregation: the predictions for s of every chunk available by s (entry s - t of the
  chunk made at t), weighted w_i = exp(-k i) (`corract.policies.aggregation`, i = 0 the newest
  in the paper's convention); a chunk whose horizon ended before s no longer counts;
- otherwise (DP, as diffusion_policy executes its queue): the newest available chunk's first m
  actions are scheduled at steps t .. t+m-1; actions for steps already past are dropped; if all
  are past, its last one runs;
- before the first chunk arrives the arm holds its initial pose (the first observation's qpos).
Every predicted chunk is kept (trajectory clusters, `corract.metrics.cluster_divergence`).
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import torch

from corract.data.grip import GripClock
from corract.policies.aggregation import aggregation_weights


def latency_steps(latency_ms: float, control_dt: float) -> int:
    """L: control steps until a chunk predicted now is available (0 within one period)."""
    if latency_ms < 0 or not math.isfinite(latency_ms):
        raise ValueError(f"latency_ms must be a finite non-negative number, got {latency_ms}")
    seconds = latency_ms / 1000.0
    return 0 if seconds <= control_dt + 1e-12 else math.ceil(seconds / control_dt - 1e-9)


class ChunkSource(Protocol):
    """Something that predicts absolute action chunks (k, D) from observations."""

    wants_info: bool

    def reset(self, obs: dict[str, Any], seed: int) -> None: ...

    def predict(self, obs: dict[str, Any], info: dict | None = None) -> np.ndarray: ...


class PolicySource:
    """A trained policy as a chunk source; it never receives `info`.

    `history` keeps the last `gap` observations so that the previous frame is the one `gap`
    steps earlier (frame 0 until t >= gap).
    """

    wants_info = False

    def __init__(self, policy: Any, gap: int) -> None:
        self.policy, self.gap = policy, int(gap)
        f = policy.features
        self.cameras, self.size = tuple(f.cameras), (f.image_height, f.image_width)
        self.prev_cameras = tuple(policy.prev_cameras)
        self.history: deque[dict[str, Any]] = deque(maxlen=self.gap + 1)
        onset = getattr(policy, "grip_onset", None)  # the grip clock the policy reads, if any
        self.clock = None if onset is None else GripClock(onset, f.fps)
        self.grip_seconds = 0.0

    def reset(self, obs: dict[str, Any], seed: int) -> None:
        self.policy.reset()
        self.history.clear()
        if self.clock is not None:
            self.clock.reset()
        torch.manual_seed(seed)  # DP's sampling noise: the same episode gives the same chunks
        self.check(obs)

    def check(self, obs: dict[str, Any]) -> None:
        for cam in self.cameras:
            if cam not in obs["images"]:
                raise ValueError(
                    f"observation has no camera {cam!r}; policy {self.policy.name} needs "
                    f"{self.cameras}"
                )
            shape = tuple(obs["images"][cam].shape[:2])
            if shape != self.size:
                raise ValueError(
                    f"camera {cam!r} renders {shape[0]}x{shape[1]} but policy "
                    f"{self.policy.name} was trained on {self.size[0]}x{self.size[1]}; set "
                    "sim.image_height/width to the policy's data.image_height/width"
                )

    def observe(self, obs: dict[str, Any]) -> None:
        """Called by the loop every step (the source keeps its own frame history and clock)."""
        self.history.append(obs)
        if self.clock is not None:  # the finger force: the last effort dim, as in the cache
            self.grip_seconds = self.clock.update(np.asarray(obs["effort"])[-1])

    @staticmethod
    def _images(obs: dict[str, Any], cams: tuple[str, ...]) -> dict[str, torch.Tensor]:
        # (H, W, 3) uint8 -> (1, 3, H, W)
        return {c: torch.from_numpy(obs["images"][c]).permute(2, 0, 1)[None] for c in cams}

    @torch.no_grad()
    def predict(self, obs: dict[str, Any], info: dict | None = None) -> np.ndarray:
        if info is not None:
            raise RuntimeError("a learned policy must not receive info (privileged state)")
        prev = self.history[0]  # gap steps ago, or frame 0 early in the episode
        batch: dict[str, Any] = {
            "qpos": torch.from_numpy(np.asarray(obs["qpos"], np.float32))[None],
            "prev_qpos": torch.from_numpy(np.asarray(prev["qpos"], np.float32))[None],
            "images": self._images(obs, self.cameras),
        }
        if "effort" in obs:
            batch["effort"] = torch.from_numpy(np.asarray(obs["effort"], np.float32))[None]
        if self.prev_cameras:
            batch["prev_images"] = self._images(prev, self.prev_cameras)
        if self.clock is not None:
            batch["grip_seconds"] = torch.tensor([self.grip_seconds], dtype=torch.float32)
        chunk = self.policy.predict_action_chunk(batch)  # (1, k, D)
        return chunk[0].float().cpu().numpy()


class ExpertSource:
    """The scripted expert through the same loop: one action per step, from privileged info."""

    wants_info = True

    def __init__(self, env: Any, settings: Any = None) -> None:
        self.env = env
        self.settings = settings  # sim.expert.ExpertSettings (None: its defaults)
        self.expert: Any = None

    def reset(self, obs: dict[str, Any], seed: int, info: dict | None = None) -> None:
        from sim.expert import ScriptedExpert

        self.expert = ScriptedExpert.from_env(self.env, seed, self.settings)
        self.expert.reset(obs, info, seed=seed)

    def observe(self, obs: dict[str, Any]) -> None:
        pass

    def predict(self, obs: dict[str, Any], info: dict | None = None) -> np.ndarray:
        return np.asarray(self.expert.act(obs, info), np.float32)[None]  # (1, D)


@dataclass
class Executor:
    """The latency model: which chunks exist, when they arrive, what runs at each step."""

    latency: int  # L, control steps
    aggregate: bool
    n_action_steps: int = 1  # m when not aggregating
    agg_k: float = 0.01
    agg_convention: str = "paper"
    chunks: list[tuple[int, np.ndarray]] = field(default_factory=list)  # (t, chunk), all kept
    next_query: int = 0
    hold: np.ndarray | None = None

    def reset(self, hold: np.ndarray) -> None:
        self.chunks, self.next_query, self.hold = [], 0, np.asarray(hold, np.float32)

    def wants_query(self, t: int) -> bool:
        return t >= self.next_query

    def add(self, t: int, chunk: np.ndarray) -> None:
        if not self.aggregate:
            chunk = chunk[: self.n_action_steps]  # the queue that runs (diffusion_policy)
        self.chunks.append((t, np.asarray(chunk, np.float32)))
        L = self.latency
        # the policy is busy for L steps; a queue asks for its successor L steps before it ends
        self.next_query = t + (max(L, 1) if self.aggregate else max(L, self.n_action_steps - L, 1))

    def action(self, s: int) -> np.ndarray:
        """The action executed at step s."""
        ready = [(t, c) for t, c in self.chunks if t + self.latency <= s]  # oldest first
        if not ready:
            return self.hold
        if not self.aggregate:
            t, c = ready[-1]
            return c[s - t] if s - t < len(c) else c[-1]
        covering = [(t, c) for t, c in ready if s - t < len(c)][::-1]  # newest first
        if not covering:
            return ready[-1][1][-1]
        preds = np.stack([c[s - t] for t, c in covering])  # (n, D)
        w = aggregation_weights(len(covering), self.agg_k, self.agg_convention).numpy()
        return (w[:, None] * preds).sum(0).astype(np.float32)


@dataclass
class Trace:
    """What one episode leaves for the metrics and figures."""

    actions: list[np.ndarray] = field(default_factory=list)  # executed, one per step
    qpos: list[np.ndarray] = field(default_factory=list)  # observed, the reset one first
    effort: list[np.ndarray] = field(default_factory=list)
    grasped: list[bool] = field(default_factory=list)
    target_speed: list[float] = field(default_factory=list)
    frames: list[np.ndarray] = field(default_factory=list)
    chunks: list[tuple[int, np.ndarray]] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)  # the last step's
    steps: int = 0
    wall_seconds: float = 0.0


def run_episode(
    env: Any,
    source: Any,
    executor: Executor,
    seed: int,
    *,
    cell: int | None = None,
    record: bool = False,
) -> Trace:
    """One closed-loop episode of `source` on `env` (reset with `seed`, and `cell` for a grid
    scenario) under `executor`; `record` keeps the side-by-side camera frames."""
    from sim.rollout import side_by_side

    t0 = time.perf_counter()
    obs, info = env.reset(seed=seed, options=None if cell is None else {"cell": cell})
    if source.wants_info:
        source.reset(obs, seed, info)
    else:
        source.reset(obs, seed)
    hold = np.asarray(obs["qpos"], np.float32)
    executor.reset(hold)
    trace = Trace()
    trace.qpos.append(hold.copy())
    trace.effort.append(np.asarray(obs["effort"], np.float32))
    if record:
        trace.frames.append(side_by_side(obs["images"]))
    step, done = 0, False
    while not done:
        source.observe(obs)
        if executor.wants_query(step):
            chunk = source.predict(obs, info) if source.wants_info else source.predict(obs)
            executor.add(step, chunk)
        action = executor.action(step)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        step += 1
        trace.actions.append(np.asarray(action, np.float32))
        trace.qpos.append(np.asarray(obs["qpos"], np.float32))
        trace.effort.append(np.asarray(obs["effort"], np.float32))
        trace.grasped.append(bool(info["grasped"]))
        trace.target_speed.append(float(info["target_speed"]))
        if record:
            trace.frames.append(side_by_side(obs["images"]))
    trace.chunks, trace.info, trace.steps = executor.chunks, info, step
    trace.wall_seconds = time.perf_counter() - t0
    return trace
