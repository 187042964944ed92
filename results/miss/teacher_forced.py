"""What a policy's chunks predict on the demonstrations themselves, by phase after the grasp.

Teacher-forced: the frames of the pair cache (the profile's 50 DART demonstrations, mostly
training frames), queried as the closed loop queries (z = 0 for ACT), binned by the grip clock
(seconds since the finger force first reached 3 N, `corract.data.grip`). Per bin, the mean J2 / J3
velocity inside the predicted chunk, (last action - first action) / (k - 1) control steps,
against the demonstration's own chunk at the same frames. A demonstration's arm is at rest from
about 3.2 s after the grasp, so a chunk there should not move.

    python results/miss/teacher_forced.py CKPT [CKPT ...] --pairs data/pairs.zarr
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

BINS = ((0.5, 1.5), (1.5, 2.5), (2.5, 3.4), (3.5, 99.0))  # s on the grip clock


def chunk_velocity(chunk: np.ndarray, dt: float) -> np.ndarray:
    """(B, k, D) chunk -> (B, 6) mean joint velocity inside it, mrad/s."""
    return 1e3 * (chunk[:, -1, :6] - chunk[:, 0, :6]) / ((chunk.shape[1] - 1) * dt)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--pairs", default="data/pairs.zarr")
    ap.add_argument("--per-bin", type=int, default=64, help="frames drawn per bin (seed 0)")
    args = ap.parse_args()

    from corract.data.dataset import PairsDataset
    from corract.policies.io import load_policy

    ds = PairsDataset(args.pairs, grip_onset=3.0)
    dt = 1.0 / float(ds.cache.attrs["fps"])
    out = {}
    for ckpt in args.checkpoints:
        policy = load_policy(ckpt).eval()
        rows = []
        for lo, hi in BINS:
            idx = np.flatnonzero((ds.grip >= lo) & (ds.grip < hi))
            idx = np.random.default_rng(0).choice(idx, min(args.per_bin, len(idx)), replace=False)
            batch = ds.get_batch(list(idx))  # the dataset spans every frame: position = frame
            obs = {k: v for k, v in batch.items() if not k.startswith("action")}
            with torch.no_grad():
                pred = policy.predict_action_chunk(obs).float().numpy()  # (B, k, D)
            k = pred.shape[1]
            demo = batch["action"][:, :k].numpy()
            p, d = chunk_velocity(pred, dt).mean(0), chunk_velocity(demo, dt).mean(0)
            pj, dj = ([round(float(x), 1) for x in v[1:3]] for v in (p, d))
            rows.append(dict(clock=[lo, hi], n=len(idx), pred_j2_j3=pj, demo_j2_j3=dj))
            print(f"{ckpt}: clock [{lo}, {hi}) s, n {len(idx)}: chunk J2/J3 {pj} mrad/s, "
                  f"demonstration {dj}")  # fmt: skip
        out[ckpt] = rows
    print(json.dumps(out))


if __name__ == "__main__":
    main()
