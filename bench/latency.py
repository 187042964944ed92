"""Per-policy `select_action` latency at batch 1, as in a closed loop.

    .venv/bin/python bench/latency.py --profile cpu --out results/bench/latency_cpu.json

Each policy is built at the profile's sizes (random weights: latency does not depend on them),
put in eval mode and fed a stream of observations in which the previous frame of step t is the
current frame of step t - 1, as a rollout gives it (so corract's F_{t-1} cache works as deployed).
The policies are timed interleaved: `--rounds` rounds, in each of which every policy makes
`--calls / --rounds` timed calls (after `--warmup` untimed calls in the first round, 3 later), so
slow spells of a shared machine hit every policy alike. The JSON holds the median and p90 per
policy over all its timed calls (>= 50), the per-round medians, and the control period of the
profile (1000 / sim.control_hz ms); `targets.corract_over_act_paired` is the median over rounds of
corract's round median over act's.

ACT and corract query the network at every call (temporal aggregation). DP predicts a horizon
every n_action_steps calls and pops its queue in between: its `median_ms` / `p90_ms` are over all
calls like the others, and `chunk_ms` (median of the calls that ran the sampler) is also given in
control periods (`chunk_control_periods`). Targets (cpu profile): corract <= 1.3x act and
corract <= half the control period (`targets`, on wall time). On a shared machine wall time
includes waiting for a core; `cpu_median_ms` (process CPU time per call, meaningful with
`--threads 1`) and `targets_cpu_time` give the load-independent figure.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from corract.compose import params_from_cli  # noqa: E402
from corract.data.atomic import write_json  # noqa: E402
from corract.policies import make_policy  # noqa: E402
from corract.policies.summary import dummy_observation, features_from_params  # noqa: E402


def _pct(values: list[float], q: float) -> float:
    s = sorted(values)
    i = min(len(s) - 1, max(0, round(q * (len(s) - 1))))
    return s[i]


def frame_stream(features, n_frames: int, seed: int):
    """Cycle through n_frames random observations; prev_images of step t = images of t - 1."""
    frames = [dummy_observation(features, (), 1, seed + i) for i in range(n_frames)]

    def obs(t: int, prev_cameras: tuple[str, ...]) -> dict:
        cur, prev = frames[t % n_frames], frames[(t - 1) % n_frames]
        return {
            "qpos": cur["qpos"],
            "prev_qpos": prev["qpos"],
            "images": cur["images"],
            "prev_images": {c: prev["images"][c] for c in prev_cameras},
            "effort": cur["effort"],
            "grip_seconds": cur["grip_seconds"],
        }

    return obs


class PolicyTimer:
    """Times one policy's `select_action` calls; its stream position persists across rounds."""

    def __init__(self, policy, stream, device: torch.device) -> None:
        self.policy, self.stream, self.device = policy.eval(), stream, device
        self.sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
        self.t = 0  # the stream's step: round r + 1 continues where round r stopped
        self.times: list[float] = []
        self.cpu_times: list[float] = []
        self.model_calls: list[float] = []
        self.round_medians: list[float] = []
        policy.reset()

    def _obs(self) -> dict:
        o = self.stream(self.t, self.policy.prev_cameras)
        move = lambda v: v.to(self.device)
        return {
            k: ({c: move(x) for c, x in v.items()} if isinstance(v, dict) else move(v))
            for k, v in o.items()
        }

    def run(self, warmup: int, calls: int) -> None:
        round_times = []
        for i in range(warmup + calls):
            obs = self._obs()
            self.t += 1
            ran_model = len(self.policy._queue) == 0  # DP's sampler runs only on an empty queue
            self.sync()
            t0, c0 = time.perf_counter(), time.process_time()
            self.policy.select_action(obs)
            self.sync()
            dt = (time.perf_counter() - t0) * 1000.0
            if i >= warmup:
                round_times.append(dt)
                self.cpu_times.append((time.process_time() - c0) * 1000.0)
                if ran_model:
                    self.model_calls.append(dt)
        self.times += round_times
        self.round_medians.append(statistics.median(round_times))

    def result(self) -> dict:
        out = {
            "median_ms": statistics.median(self.times),
            "p90_ms": _pct(self.times, 0.9),
            "mean_ms": statistics.fmean(self.times),
            # CPU time of this process per call: with --threads 1 it is the compute time the
            # call needs on a free core, whatever else the shared machine runs (wall time is not)
            "cpu_median_ms": statistics.median(self.cpu_times),
            "cpu_p90_ms": _pct(self.cpu_times, 0.9),
            "calls": len(self.times),
            "round_medians_ms": self.round_medians,
            "model_calls": len(self.model_calls),
            "chunk_ms": statistics.median(self.model_calls) if self.model_calls else None,
        }
        if hasattr(self.policy, "cache_hits"):
            out["cache_hits"] = self.policy.cache_hits
            out["cache_misses"] = self.policy.cache_misses
        return out


def time_policies(
    policies: dict, stream, warmup: int, calls: int, rounds: int, device: torch.device
) -> dict[str, dict]:
    """Interleaved timing: in each of `rounds` rounds every policy makes calls / rounds calls.

    A shared machine's slow spells then fall on every policy alike, and the per-round medians
    give a paired ratio. Each round starts with a few untimed calls (the other policies' weights
    have just gone through the caches); the first round with `warmup`.
    """
    timers = {n: PolicyTimer(p, stream, device) for n, p in policies.items()}
    per_round = -(-calls // rounds)  # ceil: at least `calls` timed calls in all
    for r in range(rounds):
        for timer in timers.values():
            timer.run(warmup if r == 0 else min(3, warmup), per_round)
        # progress without a refresh thread (it would compete for the two cores being timed)
        done = "  ".join(f"{n} {t.round_medians[-1]:.1f} ms" for n, t in timers.items())
        print(f"round {r + 1}/{rounds}: {done}", flush=True)
    return {n: t.result() for n, t in timers.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--profile", default=None, help="compose ./conf with this profile")
    ap.add_argument("--params", type=Path, default=None, help="params file (./params.yaml)")
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--policies", default="act,corract,dp")
    ap.add_argument("--calls", type=int, default=50, help="timed calls per policy (>= 50)")
    ap.add_argument("--warmup", type=int, default=10, help="untimed calls before the first round")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds (see time_policies)")
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: all cores)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.calls < 50:
        ap.error("--calls must be at least 50")
    threads = args.threads or os.cpu_count() or 1
    torch.set_num_threads(threads)
    device = torch.device(args.device)
    params = params_from_cli(args.params, args.profile)
    features = features_from_params(params)
    stream = frame_stream(features, 4, args.seed)
    period = 1000.0 / params.sim.control_hz
    names = [n.strip() for n in args.policies.split(",") if n.strip()]
    policies = {}
    for name in names:
        torch.manual_seed(args.seed)
        policies[name] = make_policy(
            name, params.policy_config(name), features, None, params.inference
        ).to(device)
    print(f"latency @ {params.profile}: {args.rounds} interleaved rounds of {names}", flush=True)
    with torch.inference_mode():
        results = time_policies(policies, stream, args.warmup, args.calls, args.rounds, device)
    for name, r in results.items():
        policy = policies[name]
        ema = getattr(policy, "ema_model", None)  # DP's EMA copy is not extra model size
        r["params"] = sum(p.numel() for p in policy.parameters()) - (
            0 if ema is None else sum(p.numel() for p in ema.parameters())
        )
        r["median_control_periods"] = r["median_ms"] / period
        if r["chunk_ms"] is not None:
            r["chunk_control_periods"] = r["chunk_ms"] / period
        print(
            f"{name:8s} median {r['median_ms']:8.2f} ms  p90 {r['p90_ms']:8.2f} ms  "
            f"(cpu time: median {r['cpu_median_ms']:8.2f} ms  p90 {r['cpu_p90_ms']:8.2f} ms)",
            flush=True,
        )
    out = {
        "profile": params.profile,
        "control_period_ms": period,
        "policies": results,
        "machine": {
            "device": str(device),
            "gpu": torch.cuda.get_device_name(device) if device.type == "cuda" else None,
            "torch_threads": threads,
            "cpu_count": os.cpu_count(),
            "load_avg_at_start": os.getloadavg(),
            "torch": torch.__version__,
            "python": platform.python_version(),
        },
    }
    if "act" in results and "corract" in results:
        ratio = results["corract"]["median_ms"] / results["act"]["median_ms"]
        paired = statistics.median(
            c / a
            for c, a in zip(
                results["corract"]["round_medians_ms"],
                results["act"]["round_medians_ms"],
                strict=True,
            )
        )
        out["targets"] = {
            "corract_over_act": ratio,
            "corract_over_act_paired": paired,  # median over rounds of the per-round ratios
            "corract_over_act_max": 1.3,
            "corract_over_half_period": results["corract"]["median_ms"] / (period / 2),
            "met": ratio <= 1.3 and results["corract"]["median_ms"] <= period / 2,
        }
        cpu_ratio = results["corract"]["cpu_median_ms"] / results["act"]["cpu_median_ms"]
        out["targets_cpu_time"] = {
            "corract_over_act": cpu_ratio,
            "corract_over_half_period": results["corract"]["cpu_median_ms"] / (period / 2),
            "met": cpu_ratio <= 1.3 and results["corract"]["cpu_median_ms"] <= period / 2,
        }
    write_json(args.out, out)
    print(json.dumps({k: out.get(k) for k in ("targets", "targets_cpu_time")}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
