"""When the learned hold latched, against the grasp, from the traces of a `corract eval`.

    python results/hold-latch/latch.py EVAL_DIR [EVAL_DIR ...] [--json OUT]

A latched chunk keeps the six arm joints at one target over all its steps (`ACTPolicy.latched`),
so the first query whose chunk is constant on J1..J6 is the latch. Per traced episode: the latch
step, the grasp step (`grasp_step` of the trace, -1: none), the delay (s) and whether the episode
succeeded (`episodes.parquet`). Counted per folder: latched in an episode that grasps (the
delay is negative where the latch came first), latched in one that never grasps (the arm froze
before it held anything), never latched. A network's chunk is never exactly
constant, so the test cannot mistake one for a latch.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

CONTROL_HZ = 10


def latch_step(z) -> int | None:
    """The control step of the first query whose chunk holds J1..J6 still; None: never."""
    arm = z["chunks"][:, :, :6]  # (n_chunks, k, 6)
    still = (np.ptp(arm, axis=1) == 0).all(axis=1)  # (n_chunks,)
    return int(z["chunk_t"][np.argmax(still)]) if still.any() else None


def rows(d: Path) -> list[dict]:
    e = pd.read_parquet(d / "episodes.parquet").set_index("seed")
    out = []
    for trace in sorted((d / "traces").glob("seed*.npz")):
        z = np.load(trace)
        seed = int(trace.stem.removeprefix("seed"))
        latch, grasp = latch_step(z), int(z["grasp_step"])
        delay = None if latch is None or grasp < 0 else (latch - grasp) / CONTROL_HZ
        out.append(
            {
                "seed": seed,
                "latch_step": latch,
                "grasp_step": grasp,
                "delay_s": delay,
                "success": bool(e.loc[seed, "success"]),
                "stopped": bool(e.loc[seed, "stopped"]),
            }
        )
    return out


def main(argv: list[str]) -> None:
    out_json = None
    if "--json" in argv:
        i = argv.index("--json")
        out_json, argv = Path(argv[i + 1]), argv[:i] + argv[i + 2 :]
    report = {}
    print(
        "| eval | traced | latched, grasps | latched, never grasps | never latched | "
        "latch - grasp (s) min / median / max | successes of the latched that grasp |"
    )
    print("|---|---|---|---|---|---|---|")
    for d in map(Path, argv):
        r = rows(d)
        held = [x for x in r if x["delay_s"] is not None]
        early = [x for x in r if x["latch_step"] is not None and x["delay_s"] is None]
        never = [x for x in r if x["latch_step"] is None]
        dl = [x["delay_s"] for x in held]
        spread = f"{min(dl):.1f} / {np.median(dl):.1f} / {max(dl):.1f}" if dl else "-"
        ok = sum(x["success"] for x in held)
        print(
            f"| {d.name} | {len(r)} | {len(held)} | {len(early)} | {len(never)} | {spread} | "
            f"{ok}/{len(held)} |"
        )
        report[d.name] = r
    if out_json is not None:
        out_json.write_text(json.dumps(report, indent=1) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
