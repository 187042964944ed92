"""Drift or jitter: how the executed joint targets move while a grasped target should be held.

    python results/hold-chase/drift.py EVAL_DIR [EVAL_DIR ...]
    python results/hold-chase/drift.py --chunks EVAL_DIR [EVAL_DIR ...]

For each traced episode (EVAL_DIR/traces, the first `eval.keep_traces` of a `corract eval`) that
grasps, over the window from the grasp + 4 s to the episode's end: per arm joint the path length
of the executed targets (sum of |step|) and their net displacement (|last - first|), both in
mrad per second of window. net / path near 1 is a steady drift in one direction; near 0 a jitter
about a fixed pose. "-": no window (the episode ended within 4 s of the grasp, or no grasp).

`--chunks` (stop 29, `results/brake-phase/`) asks where such a drift comes from. Per arm joint
over the same window (and only for episodes that grasp at least 1 s in):
- executed: the executed targets' net velocity (mrad/s, signed);
- in-chunk: the mean over the window's chunks of (last action - first action) / the chunk's span
  (mrad/s), the motion each chunk itself predicts;
- offset: the mean of (first action - qpos at the query) (mrad), how far off the pose it starts;
- cos: the cosine between the executed velocity and the targets' motion over the second before
  the grasp; near +1, the arm goes on as it was going when it grasped.
An in-chunk velocity that matches the executed one says each chunk predicts the motion the arm
then makes.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

START_S = 4  # the expert's held target is at rest 3.2 s after the grasp (median)
CONTROL_HZ = 10


def window(z, before: int = 0) -> int | None:
    """First step of the held window of a trace; None without a grasp `before` steps in, or
    with less than 1 s of window."""
    grasp, a = int(z["grasp_step"]), int(z["grasp_step"]) + START_S * CONTROL_HZ
    if grasp < before or a + CONTROL_HZ >= len(z["targets"]):
        return None
    return a


def drift(trace: Path) -> list[str] | None:
    """Window seconds, path speed and net / path per arm joint, as table cells; None: no window."""
    z = np.load(trace)
    a = window(z)
    if a is None:
        return None
    w = z["targets"][a:, :6]  # (n, 6) of targets (steps + 1, 7)
    seconds = (len(w) - 1) / CONTROL_HZ
    path = np.abs(np.diff(w, axis=0)).sum(0) * 1000.0 / seconds
    net = np.abs(w[-1] - w[0]) * 1000.0 / seconds
    ratio = np.divide(net, path, out=np.zeros_like(net), where=path > 0)
    return [
        f"{seconds:.1f}",
        " ".join(f"{p:.1f}" for p in path),
        " ".join(f"{r:.2f}" for r in ratio),
    ]


def chunk_motion(trace: Path) -> list[str] | None:
    """Window seconds, executed, in-chunk, offset and cos (see the module doc) as table cells."""
    z = np.load(trace)
    a = window(z, before=CONTROL_HZ)
    if a is None:
        return None
    grasp = int(z["grasp_step"])
    targets, qpos = z["targets"][:, :6], z["qpos"][:, :6]  # (steps + 1, 6) each
    seconds = (len(targets) - 1 - a) / CONTROL_HZ
    executed = (targets[-1] - targets[a]) / seconds  # (6,) rad/s
    approach = targets[grasp] - targets[grasp - CONTROL_HZ]  # (6,) rad over the last second
    t = z["chunk_t"]  # (n_chunks,) the step each chunk was queried at
    keep = t >= a
    chunks = z["chunks"][keep][:, :, :6]  # (n, k, 6)
    in_chunk = (chunks[:, -1] - chunks[:, 0]).mean(0) / ((chunks.shape[1] - 1) / CONTROL_HZ)
    offset = (chunks[:, 0] - qpos[t[keep]]).mean(0)  # (6,) rad
    cos = executed @ approach / (np.linalg.norm(executed) * np.linalg.norm(approach))
    mrad = lambda v: " ".join(f"{1000 * x:.1f}" for x in v)
    return [f"{seconds:.1f}", mrad(executed), mrad(in_chunk), mrad(offset), f"{cos:+.2f}"]


def main(argv: list[str]) -> None:
    chunks = "--chunks" in argv
    dirs = [a for a in argv if a != "--chunks"]
    header = (
        [
            "executed J1..J6 (mrad/s)",
            "in-chunk J1..J6 (mrad/s)",
            "offset J1..J6 (mrad)",
            "cos(executed, approach)",
        ]
        if chunks
        else ["path J1..J6 (mrad/s)", "net / path J1..J6"]
    )
    cells = chunk_motion if chunks else drift
    print("| episode | window (s) | " + " | ".join(header) + " |")
    print("|---" * (len(header) + 2) + "|")
    for d in dirs:
        for trace in sorted(Path(d, "traces").glob("*.npz")):
            row = cells(trace) or ["-"] * (len(header) + 1)
            print(f"| {Path(d).name}/{trace.stem} | " + " | ".join(row) + " |")


if __name__ == "__main__":
    main(sys.argv[1:])
