"""What a perfect hold would be worth: the policy's own episodes, the arm frozen after its grip.

A diagnostic intervention, not a policy: it runs closed-loop episodes through the evaluation's own
worker (`corract.evaluate`: the same env, chunk source and executor as `corract eval`), and from
the first control step at which the finger force the policy reads (|last dim of `effort`|, the
grip clock's rule) reaches `--onset` N it replaces the six arm joints of every executed action by
the arm's joint targets of that step; the gripper keeps the policy's command. Everything before
that step is the policy's, so the grasps are its own; what changes is only the hold after them.
The episode's success is judged by the environment as in `corract eval`.

    python results/act-demos/freeze_probe.py --checkpoint CKPT --params P --seeds 100000-100049 \
        --out results/act-demos/freeze-act-e6-d100.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


class FreezeAfterGrip:
    """The env, with the arm's targets held from the step the finger force reaches `onset`."""

    def __init__(self, env, onset: float) -> None:
        self.env, self.onset = env, onset
        self.frozen: np.ndarray | None = None
        self.force = 0.0
        self.freeze_step: int | None = None
        self.steps = 0

    def __getattr__(self, name):
        return getattr(self.env, name)

    def reset(self, **kw):
        self.frozen, self.freeze_step, self.steps = None, None, 0
        obs, info = self.env.reset(**kw)
        self.force = abs(float(obs["effort"][-1]))
        return obs, info

    def step(self, action):
        action = np.array(action, dtype=np.float32, copy=True)
        if self.frozen is None and self.force >= self.onset:
            self.frozen, self.freeze_step = action[:6].copy(), self.steps
        if self.frozen is not None:
            action[:6] = self.frozen
        out = self.env.step(action)
        self.force = abs(float(out[0]["effort"][-1]))
        self.steps += 1
        return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--policy", default="act")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--seeds", default="100000-100049")
    ap.add_argument("--onset", type=float, default=3.0, help="finger force (N) that freezes")
    ap.add_argument("--out", required=True, help="write the rows here (JSON)")
    args = ap.parse_args()

    from corract import evaluate as ev
    from corract.compose import params_from_cli
    from corract.rollout import run_episode

    a, _, b = args.seeds.partition("-")
    params = params_from_cli(args.params)
    spec = ev.EvalSpec(
        policy=args.policy, checkpoint=args.checkpoint, scenario="standard", cells=(None,),
        seeds=tuple(range(int(a), int(b or a) + 1)), sim=params.sim, gap=params.data.pair_gap,
        latency_ms=0.0, spacecraft=params.spacecraft, keep_traces=0, record=0,
        inference=params.inference,
    )  # fmt: skip
    ev._init_worker(spec)
    env = FreezeAfterGrip(ev._WORKER["env"], args.onset)
    rows = []
    for seed in spec.seeds:
        info = run_episode(env, ev._WORKER["source"], ev._WORKER["executor"], seed).info
        row = dict(
            seed=seed,
            freeze_t=None if env.freeze_step is None else env.freeze_step * params.sim.control_dt,
            success=bool(info["is_success"]),
            held_at_end=bool(info["grasped"]),
            at_rest_s=float(info["at_rest_seconds"]),
            masd={k: round(v, 4) for k, v in info["masd"].items()},
            lost=bool(info["target_lost"]),
        )
        rows.append(row)
        print(json.dumps(row), flush=True)
    Path(args.out).write_text(json.dumps(rows, indent=1))
    k = sum(r["success"] for r in rows)
    print(f"{k}/{len(rows)} successes with the arm frozen after the grip's onset")


if __name__ == "__main__":
    main()
