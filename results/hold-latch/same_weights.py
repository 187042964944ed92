"""Whether two policy files hold the same network: every state_dict tensor, the config, the stats.

    python results/hold-latch/same_weights.py models/act.ckpt act-hold-halt-d100.ckpt

A policy file's sha256 differs between two trainings of the same weights (its `extra` holds the
git commit and the run's metrics), so stop 38 compared the pipeline's models with stop 37's
this way.
"""

import sys

import torch


def main(a_path: str, b_path: str) -> int:
    a = torch.load(a_path, weights_only=True, map_location="cpu")
    b = torch.load(b_path, weights_only=True, map_location="cpu")
    sa, sb = a["state_dict"], b["state_dict"]
    if sa.keys() != sb.keys():
        print(f"different tensors: {sorted(set(sa) ^ set(sb))}")
        return 1
    same = all(torch.equal(sa[k], sb[k]) for k in sa)
    stats = all(
        torch.equal(torch.as_tensor(a["stats"][k]), torch.as_tensor(b["stats"][k]))
        for k in a["stats"]
    )
    print(
        f"{len(sa)} tensors bit-identical: {same}; "
        f"config equal: {a['config'] == b['config']}; stats equal: {stats}"
    )
    return 0 if same and stats and a["config"] == b["config"] else 1


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
