"""How jagged are Diffusion Policy's sampled chunks, against the demonstrations' own?

Run from a workspace whose `data/pairs.zarr` the policy was trained on:
`python results/three-policies/dp_chunks.py CKPT [CKPT ...]`. For the first 8 validation samples
(the split of `train.val_fraction`, seed fixed) it samples one chunk per policy file with each
sampler and prints the mean |second difference| of the six arm joints along the chunk (rad), the
same of the demonstrated chunk, and the mean |predicted - demonstrated| action. One thread, torch
seed 0: the numbers repeat on one machine (floating point may differ across CPUs).
"""

import sys
from pathlib import Path

import numpy as np
import torch

from corract.compose import params_from_cli
from corract.nn.schedulers import NoiseScheduler
from corract.policies.io import load_policy
from corract.train import make_datamodule

SAMPLERS = (("ddim", 10), ("ddpm", 100))


def main(paths: list[str]) -> None:
    torch.set_num_threads(1)
    params = params_from_cli()
    for path in paths:
        pol = load_policy(path).eval()
        c = pol.config
        dm = make_datamodule(params, Path(params.paths.pairs), pol.prev_cameras)
        dm.setup("fit")
        batch = next(iter(dm.val_dataloader()))
        b = {
            k: v[:8] if torch.is_tensor(v) else {n: x[:8] for n, x in v.items()}
            for k, v in batch.items()
            if torch.is_tensor(v) or isinstance(v, dict)
        }
        gt = b["action"][:, : c.horizon, :6].numpy()  # (8, horizon, 6)
        d2_gt = np.abs(np.diff(gt, 2, axis=1)).mean()
        for kind, n in SAMPLERS:
            torch.manual_seed(0)
            pol.scheduler = NoiseScheduler(
                c.num_train_timesteps,
                c.beta_schedule,
                kind,
                c.clip_sample,
                c.clip_sample_range,
                c.beta_start,
                c.beta_end,
            )
            pol.scheduler.set_timesteps(n)
            pred = pol.predict_action_chunk(b)[:, :, :6].numpy()  # (8, horizon, 6)
            print(
                f"{path} {kind} {n}: |d2| predicted {np.abs(np.diff(pred, 2, axis=1)).mean():.4f}"
                f" demonstrated {d2_gt:.4f} rad; |predicted - demonstrated| "
                f"{np.abs(pred - gt).mean():.4f} rad"
            )


if __name__ == "__main__":
    main(sys.argv[1:])
