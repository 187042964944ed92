"""Closed-loop evaluation throughput: episodes per second with 1 and 2 worker processes.

    .venv/bin/python bench/eval_throughput.py --profile cpu --out results/bench/eval_throughput.json

For each policy (`--policies`; trained checkpoints from `--models` when they exist, else the
profile's sizes with random weights: the cost of a step does not depend on the weights, though
episode lengths do, since a policy that never grasps runs to the time limit) it runs the same
`--episodes` seeded `standard` episodes through `corract.evaluate.evaluate` with each worker
count, `--rounds` times in ABBA order (1, 2, 2, 1 workers for 2 rounds, so that a drift of the
host's speed during the run slows both alike), and records episodes/s and control steps/s (wall
clock, including the workers' start-up), the speed-up of 2 workers over 1, and whether the rows
of every run were identical. Target: >= 1.8x with 2 workers on the 2-core machine (issue 5/9).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from corract.compose import params_from_cli
from corract.data.atomic import atomic_file
from corract.evaluate import EvalSpec, evaluate
from corract.policies import make_policy
from corract.policies.io import save_policy
from corract.policies.summary import features_from_params

TARGET_SPEEDUP = 1.8


def checkpoint_for(policy: str, params, models: Path, scratch: Path) -> tuple[str, str]:
    """A trained checkpoint if there is one, else a random-weight policy of the profile."""
    path = models / f"{policy}.ckpt"
    if path.is_file():
        return str(path), "trained"
    torch.manual_seed(0)
    net = make_policy(policy, params.policy_config(policy), features_from_params(params, 7), None)
    return str(save_policy(net, scratch / f"{policy}.ckpt")), "random weights"


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--profile", default=None, help="compose ./conf with this profile")
    ap.add_argument("--params", type=Path, default=None, help="params file (./params.yaml)")
    ap.add_argument("--policies", nargs="+", default=["act", "corract"])
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=2, help="rounds of 1 and 2 workers, ABBA order")
    ap.add_argument("--seed", type=int, default=500_000)
    ap.add_argument("--latency-ms", type=float, default=0.0)
    ap.add_argument("--models", type=Path, default=Path("models"))
    args = ap.parse_args(argv)
    if args.rounds < 1 or args.episodes < 1:
        ap.error("--rounds and --episodes must be at least 1")
    params = params_from_cli(args.params, args.profile)
    results = {}
    with tempfile.TemporaryDirectory() as scratch:
        for name in args.policies:
            ckpt, kind = checkpoint_for(name, params, args.models, Path(scratch))
            spec = EvalSpec(
                policy=name,
                checkpoint=ckpt,
                scenario="standard",
                cells=(None,),
                seeds=tuple(args.seed + i for i in range(args.episodes)),
                sim=params.sim,
                gap=params.data.pair_gap,
                latency_ms=args.latency_ms,
                spacecraft=params.spacecraft,
                keep_traces=0,
                record=0,
            )
            # ABBA order (1, 2, 2, 1 workers for 2 rounds): a host whose speed drifts during
            # the run (measured here: 20 % within an hour) slows both counts alike
            order = [w for r in range(args.rounds) for w in ((1, 2) if r % 2 == 0 else (2, 1))]
            walls: dict[int, float] = {1: 0.0, 2: 0.0}
            steps: dict[int, int] = {1: 0, 2: 0}
            rows = []
            for workers in order:
                t0 = time.perf_counter()
                out = evaluate(spec, workers=workers)
                wall = time.perf_counter() - t0
                walls[workers] += wall
                steps[workers] += sum(
                    round(r["row"]["episode_seconds"] * spec.sim.control_hz) for r in out
                )
                rows.append(
                    [{k: v for k, v in r["row"].items() if k != "wall_seconds"} for r in out]
                )
                print(f"{name} x{workers}: {wall:.1f} s", file=sys.stderr, flush=True)
            runs = {w: order.count(w) for w in (1, 2)}
            per = {
                w: {
                    "runs": runs[w],
                    "wall_s": walls[w] / runs[w],
                    "episodes_per_s": runs[w] * len(out) / walls[w],
                    "steps_per_s": steps[w] / walls[w],
                }
                for w in (1, 2)
            }
            speedup = per[2]["episodes_per_s"] / per[1]["episodes_per_s"]
            first = json.dumps(rows[0], default=str)
            results[name] = {
                "weights": kind,
                "workers": per,
                "speedup_2_over_1": speedup,
                "rows_identical": all(json.dumps(r, default=str) == first for r in rows),
                "meets_target": speedup >= TARGET_SPEEDUP,
            }
    report = {
        "profile": params.profile,
        "episodes": args.episodes,
        "rounds": args.rounds,
        "target_speedup": TARGET_SPEEDUP,
        "policies": results,
        "cpu_count": os.cpu_count(),
        "load_avg_at_end": os.getloadavg(),
    }
    with atomic_file(args.out) as tmp:
        tmp.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps({k: v["speedup_2_over_1"] for k, v in results.items()}, indent=2))
    return report


if __name__ == "__main__":
    main()
