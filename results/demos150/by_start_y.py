"""Grasps and strict successes by the target's start y, for the tables of README.md.

Run from the repository root: `python results/demos150/by_start_y.py`. The start pose of each
seed is `info["target_pose"]` after `env.reset(seed=s)` (the same reset `corract eval` and
`corract data record` do), so the bins need no stored state.
"""

import pandas as pd

from sim.env import make_env

BINS = [-0.09, -0.03, 0.0, 0.03, 0.09]
RUNS = {
    "50 x 8": "results/velocity/corract-absd-standard/episodes.parquet",
    "150 x 3": "results/demos150/corract-d150-standard/episodes.parquet",
}


def main() -> None:
    env = make_env("standard", image_height=48, image_width=64)
    start_y = {}
    for seed in [*range(150), *range(100000, 100050)]:
        _, info = env.reset(seed=seed)
        start_y[seed] = float(info["target_pose"][1])
    env.close()
    demos = pd.cut(pd.Series([start_y[s] for s in range(150)]), BINS)
    table = {
        "demonstrations 0-49": demos[:50].value_counts(sort=False),
        "demonstrations 0-149": demos.value_counts(sort=False),
    }
    for name, path in RUNS.items():
        d = pd.read_parquet(path)
        d["bin"] = pd.cut(d.seed.map(start_y), BINS)
        g = d.groupby("bin", observed=False)
        table[f"test episodes ({name})"] = g.size()
        table[f"ever grasped, {name}"] = g.ever_grasped.sum()
        table[f"strict successes, {name}"] = g.success.sum()
    print(pd.DataFrame(table).T.to_string())


if __name__ == "__main__":
    main()
