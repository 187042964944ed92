"""Predicted chunk steps past a demonstration's end against the hold (the repeated last action).

    python results/nearest-hold/end_probe.py CHECKPOINT PAIRS

Teacher-forced on the last 15 frames of every validation episode (./params.yaml's split): the
policy predicts a chunk from each frame, and the error is the largest joint error (rad, arm
joints) of each chunk step against the served action, split into the steps past the episode's
end (the hold) and the steps before it (the demonstration). With `train.end_padding: mask`
the former never entered the loss.
"""

from __future__ import annotations

import sys

import numpy as np
import torch

from corract.config import load_params
from corract.policies.io import load_policy
from corract.train import make_datamodule


def main(checkpoint: str, pairs: str) -> None:
    torch.manual_seed(0)
    policy = load_policy(checkpoint)
    policy.eval()
    dm = make_datamodule(load_params("params.yaml"), pairs, tuple(policy.prev_cameras))
    dm.setup()
    ds, ends = dm.val_set, dm.val_set.cache.episode_ends
    past, before = [], []
    for e in dm.val_episodes:
        for t in range(ends[e] - 15, ends[e]):
            batch = ds.get_batch([int(np.flatnonzero(ds.indices == t)[0])])
            with torch.no_grad():
                pred = policy.predict_action_chunk(batch)[0, :, :6].float().numpy()  # (k, 6)
            err = np.abs(pred - batch["action"][0, :, :6].numpy()).max(axis=1)  # (k,)
            is_past = t + np.arange(len(err)) >= ends[e]  # chunk steps beyond the last frame
            past += list(err[is_past])
            before += list(err[~is_past])
    for name, x in (("past the end", past), ("before the end", before)):
        print(
            f"{name}: {len(x)} chunk steps, largest joint error median {np.median(x):.4f} rad, "
            f"90th percentile {np.percentile(x, 90):.4f}"
        )


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
