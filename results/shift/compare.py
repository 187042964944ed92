"""Closed-loop outcomes of several evaluations of the same seeds, and how two of them differ.

    python results/shift/compare.py BASELINE_DIR OTHER_DIR [OTHER_DIR ...]

Each DIR is a `corract eval --out` folder. For each it prints the counts over its episodes
(strict success, ever grasped, stopped, target lost, wheel saturated), the 95% Wilson interval of
strict success, and the mean MASD of J1 / J2. For each OTHER it then counts the seeds that
succeed with both, with the baseline only and with OTHER only, and gives a two-sided exact sign
test on the discordant seeds (the paired test for two policies on the same episodes).
"""

from __future__ import annotations

import sys
from math import comb
from pathlib import Path

import pandas as pd

from corract.metrics import wilson_interval


def sign_test(a: int, b: int) -> float:
    """Two-sided exact binomial p of a split a:b of discordant pairs under p = 1/2."""
    n, k = a + b, min(a, b)
    if n == 0:
        return 1.0
    return min(1.0, 2 * sum(comb(n, i) for i in range(k + 1)) / 2**n)


def summary(d: pd.DataFrame) -> str:
    n, s = len(d), int(d["success"].sum())
    lo, hi = wilson_interval(s, n)
    counts = " | ".join(
        str(int(d[c].sum())) for c in ("ever_grasped", "stopped", "target_lost", "wheel_saturated")
    )
    return (
        f"{s}/{n} = {100 * s / n:.0f}% [{100 * lo:.1f}, {100 * hi:.1f}] | {counts} | "
        f"{d['masd_j1'].mean():.3f} / {d['masd_j2'].mean():.3f}"
    )


def main(dirs: list[Path]) -> None:
    frames = {p: pd.read_parquet(p / "episodes.parquet").set_index("seed") for p in dirs}
    cols = "eval | checkpoint | strict [95% Wilson] | grasped | stopped | lost | saturated"
    cols += " | MASD J1 / J2"
    print(f"| {cols} |")
    print("|---|---|---|---|---|---|---|---|")
    for p, d in frames.items():
        print(f"| {p.name} | {d['checkpoint_hash'].iloc[0][:16]} | {summary(d)} |")
    base_dir, base = dirs[0], frames[dirs[0]]
    for p in dirs[1:]:
        d = frames[p]
        seeds = base.index.intersection(d.index)
        if len(seeds) != len(base) or len(seeds) != len(d):
            raise SystemExit(
                f"{p}: its seeds differ from {base_dir}'s; a paired comparison needs the same"
            )
        a, b = base.loc[seeds, "success"].astype(bool), d.loc[seeds, "success"].astype(bool)
        only_a, only_b = int((a & ~b).sum()), int((~a & b).sum())
        print(
            f"\n{p.name} vs {base_dir.name}: both {int((a & b).sum())}, "
            f"{base_dir.name} only {only_a}, {p.name} only {only_b}; "
            f"two-sided sign test p = {sign_test(only_a, only_b):.3f}"
        )


if __name__ == "__main__":
    if len(sys.argv) < 3:
        raise SystemExit(__doc__)
    main([Path(a) for a in sys.argv[1:]])
