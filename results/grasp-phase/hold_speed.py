"""How fast the arm is still commanded to move after the grasp, from an evaluation's traces.

    python results/grasp-phase/hold_speed.py EVAL_DIR [EVAL_DIR ...]

For each episode in EVAL_DIR/traces (the first `eval.keep_traces` episodes of a `corract eval`,
the expert's included), the executed joint targets of J2 and J3 (the shoulder and elbow, the
joints that carry the approach) are differenced over the 1 s that starts at the grasp + dt, dt in
-1, 0, 1, 2, 4, 8 s; printed as J2/J3 in mrad/s. "-": the episode had ended (a success ends 1 s
after the held target comes to rest).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

OFFSETS_S = (-1, 0, 1, 2, 4, 8)
CONTROL_HZ = 10
JOINTS = (1, 2)  # J2, J3


def hold_speeds(trace: Path) -> dict[int, tuple[float, float]] | None:
    z = np.load(trace)
    grasp, targets = int(z["grasp_step"]), z["targets"]  # targets: (steps, 7)
    if grasp < 0:
        return None
    out = {}
    for dt in OFFSETS_S:
        t = grasp + dt * CONTROL_HZ
        if t >= 0 and t + CONTROL_HZ < len(targets):
            step = np.abs(targets[t + CONTROL_HZ] - targets[t]) * 1000.0  # mrad over 1 s
            out[dt] = (float(step[JOINTS[0]]), float(step[JOINTS[1]]))
    return out


def main(dirs: list[str]) -> None:
    print("| episode | " + " | ".join(f"{dt:+d} s" for dt in OFFSETS_S) + " |")
    print("|---" * (len(OFFSETS_S) + 1) + "|")
    for d in dirs:
        for trace in sorted(Path(d, "traces").glob("*.npz")):
            speeds = hold_speeds(trace)
            if speeds is None:
                cells = ["no grasp"] + [""] * (len(OFFSETS_S) - 1)
            else:
                cells = [
                    f"{speeds[dt][0]:.0f}/{speeds[dt][1]:.0f}" if dt in speeds else "-"
                    for dt in OFFSETS_S
                ]
            print(f"| {Path(d).name}/{trace.stem} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(sys.argv[1:])
