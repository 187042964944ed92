"""Offline check of a policy's chunks on the validation episodes of a pair cache.

    python results/dp-diagnosis/offline.py models/dp.ckpt data/pairs.zarr --out dp.json
    python results/dp-diagnosis/offline.py models/dp.ckpt data/pairs.zarr --steps 100 --out ...

For `--frames` frames spread evenly over the validation episodes (the split training used), the
policy predicts a chunk from the recorded observation (no closed loop, so no compounding error
and no latency). Per arm joint it reports, over the first `horizon` steps (DP's 16):
- `l1`: mean |predicted - demonstrated| target (rad);
- `rough_pred` / `rough_demo`: mean |a[j+1] - 2 a[j] + a[j-1]| / dt^2 (rad/s^2) within a chunk,
  the same second difference the MASD success rule applies to executed targets;
- `spread` (DP only): mean over steps of the std across `--samples` samples of one observation.
So it separates "the network has not learned the demonstrations" (large l1 on the frames it was
validated on) from "a learned chunk is rough inside itself" (rough_pred >> rough_demo) and from
what the closed loop adds (neither). `--steps N` samples DP with N DDIM steps instead of its
own, `--raw` with the trained weights instead of their EMA.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np
import torch

from corract.config import load_params
from corract.data.dataset import PairsDataset, frames_of, split_episodes
from corract.policies.io import load_policy

ARM = 6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("policy")
    ap.add_argument("pairs")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--frames", type=int, default=96)
    ap.add_argument("--samples", type=int, default=4)
    ap.add_argument("--steps", type=int, default=None, help="DDIM steps (DP only)")
    ap.add_argument("--horizon", type=int, default=16)
    ap.add_argument("--raw", action="store_true", help="DP: the trained weights, not the EMA")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    params = load_params(a.params)
    policy = load_policy(a.policy)
    is_dp = policy.name == "dp"
    if is_dp and a.steps is not None:
        policy.scheduler.set_timesteps(a.steps)
    if is_dp and a.raw:
        policy.ema_model = None  # predict_action_chunk then samples with the trained weights
    ds0 = PairsDataset(a.pairs)
    _, val = split_episodes(len(ds0.cache.episode_ends), params.data.val_fraction, params.seed)
    frames = frames_of(val, ds0.cache.episode_ends)
    ds = PairsDataset(
        a.pairs,
        frames,
        getattr(policy, "prev_cameras", ()),
        cache=ds0.cache,
        end_padding=params.train.end_padding,
        grip_onset=getattr(policy, "grip_onset", None),
        hold_label=getattr(policy, "hold_label", None),
    )
    pick = np.linspace(0, len(ds) - 1, a.frames).round().astype(int)
    dt = 1.0 / float(ds0.cache.attrs["fps"])  # every pair cache records its rate
    hz = a.horizon
    l1, rp, rd, spread = [], [], [], []
    for lo in range(0, len(pick), 16):
        batch = ds.get_batch(pick[lo : lo + 16])
        obs = {k: v for k, v in batch.items() if k not in ("action", "action_is_pad")}
        obs["images"] = {c: v.float() / 255 for c, v in batch["images"].items()}
        obs["prev_images"] = {c: v.float() / 255 for c, v in batch["prev_images"].items()}
        demo = batch["action"][:, :hz, :ARM].double()  # (B, hz, 6)
        valid = ~batch["action_is_pad"][:, :hz].bool()  # (B, hz)
        draws = []
        for s in range(a.samples if is_dp else 1):
            torch.manual_seed(1000 * lo + s)
            policy.reset()
            draws.append(policy.predict_action_chunk(obs)[:, :hz, :ARM].double())
        pred = torch.stack(draws)  # (S, B, hz, 6)
        m = valid[None, :, :, None].double()
        l1.append(((pred - demo).abs() * m).sum((0, 1, 2)) / (m.sum((0, 1, 2)) * pred.shape[0]))
        sec = lambda x: (x[..., 2:, :] - 2 * x[..., 1:-1, :] + x[..., :-2, :]).abs() / dt**2
        v3 = (valid[:, 2:] & valid[:, :-2])[:, :, None].double()  # (B, hz-2, 1)
        rp.append((sec(pred) * v3).sum((0, 1, 2)) / (v3.sum() * pred.shape[0]))
        rd.append((sec(demo) * v3).sum((0, 1)) / v3.sum())
        if pred.shape[0] > 1:
            spread.append(pred.std(0).mean((0, 1)))
    mean = lambda xs: [round(float(v), 5) for v in torch.stack(xs).mean(0)]
    out = {
        "policy": a.policy,
        "name": policy.name,
        "frames": len(pick),
        "val_episodes": [int(e) for e in val],
        "ddim_steps": a.steps,
        "ema": is_dp and not a.raw,
        "l1_rad": mean(l1),
        "rough_pred_rad_s2": mean(rp),
        "rough_demo_rad_s2": mean(rd),
        "spread_rad": mean(spread) if spread else None,
    }
    with open(a.out, "w") as f:
        json.dump(out, f, indent=1)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
