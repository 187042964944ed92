"""Where a learned policy's episodes go wrong before the grasp (a probe, privileged state).

Runs closed-loop episodes through the evaluation's own worker (`corract.evaluate`: the same env,
chunk source and executor as `corract eval`), and records from `info` at every control step what
the policy never sees: the tool centre point, the grasp points of both fins, and the commanded
gripper opening. Per episode it prints the fin the expert's "nearest" rule takes (nearest the tool
at the start), the closest the TCP came to that fin and to either fin, when the commanded gripper
first went below the fin width plus 2 x the expert's clearance (the expert's "close" target),
the TCP's offset from the fin at that moment (x, y, z in mm), and the outcome.

    python results/miss/miss_probe.py --checkpoint CKPT --params P --seeds 100000-100049 \
        --out results/miss/act-e6.json
    python results/miss/miss_probe.py --summarize results/miss/act-e6*.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def parse_seeds(text: str) -> list[int]:
    a, _, b = text.partition("-")
    return list(range(int(a), int(b or a) + 1))


class InfoRecorder:
    """The env with every step's privileged geometry kept (reset clears it)."""

    def __init__(self, env) -> None:
        self.env, self.rows = env, []

    def __getattr__(self, name):
        return getattr(self.env, name)

    def _keep(self, info, action=None):
        self.rows.append(
            dict(
                tcp=np.asarray(info["tcp_position"], float),
                fins=np.asarray(info["grasp_features"], float)[:, :3],
                grip=None if action is None else float(action[6]),
                grasped=bool(info["grasped"]),
            )
        )

    def reset(self, **kw):
        self.rows = []
        obs, info = self.env.reset(**kw)
        self._keep(info)
        return obs, info

    def step(self, action):
        out = self.env.step(action)
        self._keep(out[4], action)
        return out


def outcome(row: dict) -> str:
    """One class per episode: what the policy did at its first close, and how it ended."""
    if row["success"]:
        return "success"
    if row["grasp_t"] is not None:
        return "grasped, not a success" + (" (lost)" if row["lost"] else "")
    if row["close_offset_mm"] is None:
        return "never closed"
    if row["close_offset_mm"][2] > 20:
        return "closed above the fin (z > 20 mm)"
    if row["close_fin"] != row["fin"]:
        return "closed nearer the other fin"
    return "closed beside the fin"


def summarize(rows: list[dict]) -> dict[str, int]:
    counts: dict[str, int] = {}
    for r in rows:
        counts[outcome(r)] = counts.get(outcome(r), 0) + 1
    return dict(sorted(counts.items(), key=lambda kv: -kv[1]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint")
    ap.add_argument("--policy", default="act")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--seeds", default="100000-100049")
    ap.add_argument("--latency-ms", type=float, default=0.0)
    ap.add_argument("--out", help="write the rows here (JSON)")
    ap.add_argument("--summarize", nargs="+", help="instead: count the outcomes of these files")
    args = ap.parse_args()
    if args.summarize:
        rows = [r for f in args.summarize for r in json.loads(Path(f).read_text())]
        print(json.dumps({"episodes": len(rows), **summarize(rows)}, indent=1))
        return
    if not args.out or not args.checkpoint:
        ap.error("--checkpoint and --out are needed to run episodes")

    from corract import evaluate as ev
    from corract.compose import params_from_cli
    from corract.rollout import run_episode
    from sim.expert import FEATURE_WIDTH, ExpertSettings

    params = params_from_cli(args.params)
    spec = ev.EvalSpec(
        policy=args.policy, checkpoint=args.checkpoint, scenario="standard", cells=(None,),
        seeds=tuple(parse_seeds(args.seeds)), sim=params.sim, gap=params.data.pair_gap,
        latency_ms=args.latency_ms, spacecraft=params.spacecraft, keep_traces=0, record=0,
        inference=params.inference,
    )  # fmt: skip
    ev._init_worker(spec)
    w = ev._WORKER
    env = InfoRecorder(w["env"])
    close_at = FEATURE_WIDTH + 2 * ExpertSettings().close_clearance
    out = []
    for seed in spec.seeds:
        trace = run_episode(env, w["source"], w["executor"], seed)
        rows = env.rows
        tcp = np.stack([r["tcp"] for r in rows])  # (T+1, 3)
        fins = np.stack([r["fins"] for r in rows])  # (T+1, F, 3)
        d = np.linalg.norm(fins - tcp[:, None], axis=2)  # (T+1, F)
        fin = int(np.argmin(d[0]))  # the "nearest" rule's fin
        grips = np.array([np.nan] + [r["grip"] for r in rows[1:]])
        closing = np.flatnonzero(grips < close_at)
        grasp = np.flatnonzero([r["grasped"] for r in rows])
        c = int(closing[0]) if len(closing) else None
        info = trace.info
        off = None if c is None else (1e3 * (tcp[c] - fins[c, fin])).round(1).tolist()
        row = dict(
            seed=seed,
            fin=fin,
            min_mm=float(d[:, fin].min() * 1e3),
            min_any_mm=float(d.min() * 1e3),
            t_min=float(np.argmin(d[:, fin]) * params.sim.control_dt),
            close_t=None if c is None else c * params.sim.control_dt,
            close_offset_mm=off,
            close_fin=None if c is None else int(np.argmin(d[c])),
            grasp_t=None if not len(grasp) else float(grasp[0] * params.sim.control_dt),
            success=bool(info["is_success"]),
            held_at_end=bool(info["grasped"]),
            at_rest_s=float(info["at_rest_seconds"]),
            masd={k: round(v, 4) for k, v in info["masd"].items()},
            lost=bool(info["target_lost"]),
            seconds=float(info["time"]),
        )
        out.append(row)
        print(json.dumps(row), flush=True)
    Path(args.out).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
