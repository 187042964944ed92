"""Drift or jitter: how the executed joint targets move while a grasped target should be held.

    python results/hold-chase/drift.py EVAL_DIR [EVAL_DIR ...]

For each traced episode (EVAL_DIR/traces, the first `eval.keep_traces` of a `corract eval`) that
grasps, over the window from the grasp + 4 s to the episode's end: per arm joint the path length
of the executed targets (sum of |step|) and their net displacement (|last - first|), both in
mrad per second of window. net / path near 1 is a steady drift in one direction; near 0 a jitter
about a fixed pose. "-": no window (the episode ended within 4 s of the grasp, or no grasp).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

START_S = 4  # the expert's held target is at rest 3.2 s after the grasp (median)
CONTROL_HZ = 10


def drift(trace: Path) -> tuple[float, np.ndarray, np.ndarray] | None:
    """The window's seconds, path and net speed (mrad/s) per arm joint; None without one."""
    z = np.load(trace)
    grasp, targets = int(z["grasp_step"]), z["targets"][:, :6]  # targets: (steps + 1, 7)
    a = grasp + START_S * CONTROL_HZ
    if grasp < 0 or a + CONTROL_HZ >= len(targets):
        return None
    w = targets[a:]  # (n, 6)
    seconds = (len(w) - 1) / CONTROL_HZ
    path = np.abs(np.diff(w, axis=0)).sum(0) * 1000.0 / seconds
    net = np.abs(w[-1] - w[0]) * 1000.0 / seconds
    return seconds, path, net


def main(dirs: list[str]) -> None:
    print("| episode | window (s) | path J1..J6 (mrad/s) | net / path J1..J6 |")
    print("|---|---|---|---|")
    for d in dirs:
        for trace in sorted(Path(d, "traces").glob("*.npz")):
            out = drift(trace)
            name = f"{Path(d).name}/{trace.stem}"
            if out is None:
                print(f"| {name} | - | - | - |")
                continue
            seconds, path, net = out
            ratio = np.divide(net, path, out=np.zeros_like(net), where=path > 0)
            print(
                f"| {name} | {seconds:.1f} | "
                + " ".join(f"{p:.1f}" for p in path)
                + " | "
                + " ".join(f"{r:.2f}" for r in ratio)
                + " |"
            )


if __name__ == "__main__":
    main(sys.argv[1:])
