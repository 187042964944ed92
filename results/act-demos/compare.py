"""act-e6 on 50, 100 and 150 demonstrations and act-gchm on 100: strict success and grasps on the
same 50 test seeds, and each larger set paired against every 50-demonstration training of act-e6.

    PYTHONPATH=. python results/act-demos/compare.py

Baselines (act-e6, 50 demonstrations, 8 epochs, three trainings): stop 28's
(`results/hold-chase/act-e6-standard/`), stop 33's seed 1 (`results/act-e6-seeds/`) and stop 34's
retrain (`results/miss/act-e6.json`, the probe's rows: the evaluation's own worker, so the same
episodes as `corract eval`). "Grasped": the fingers held the target at some step
(`ever_grasped`; the probe's `grasp_t`). With `freeze-*.json` beside an evaluation (the rows of
`freeze_probe.py`), it also prints the successes with the arm frozen after the grip's onset.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from corract.metrics import wilson_interval
from results.shift.compare import sign_test

HERE = Path(__file__).resolve().parent
RESULTS = HERE.parent


def _eval(d: Path) -> pd.DataFrame:
    e = pd.read_parquet(d / "episodes.parquet").set_index("seed")
    return pd.DataFrame({"success": e["success"].astype(bool), "grasped": e["ever_grasped"]})


def _probe(f: Path) -> pd.DataFrame:
    rows = {r["seed"]: r for r in json.loads(f.read_text())}
    return pd.DataFrame(
        {
            "success": {s: bool(r["success"]) for s, r in rows.items()},
            "grasped": {s: r["grasp_t"] is not None for s, r in rows.items()},
        }
    ).sort_index()


def _frac(s: pd.Series) -> str:
    k, n = int(s.sum()), len(s)
    lo, hi = wilson_interval(k, n)
    return f"{k}/{n} [{100 * lo:.1f}, {100 * hi:.1f}]"


def main() -> None:
    base = {
        "act-e6 stop 28 (seed 0)": _eval(RESULTS / "hold-chase" / "act-e6-standard"),
        "act-e6 stop 33 (seed 1)": _eval(RESULTS / "act-e6-seeds" / "act-e6-seed1-standard"),
        "act-e6 stop 34 (seed 0 again)": _probe(RESULTS / "miss" / "act-e6.json"),
    }
    new = {
        name: _eval(HERE / f"{name}-standard")
        for name in ("act-e6-d100", "act-e6-d150", "act-gchm-d100")
        if (HERE / f"{name}-standard" / "episodes.parquet").is_file()
    }
    print("| policy | strict [95% Wilson] | grasped [95% Wilson] | strict, arm frozen after grip |")
    print("|---|---|---|---|")
    pooled = pd.concat(base.values())
    rows = {**base, "act-e6, 50 demos, three trainings": pooled, **new}
    frozen_files = {"act-e6 stop 34 (seed 0 again)": "freeze-act-e6-stop34.json"}
    for name, d in rows.items():
        frozen = HERE / frozen_files.get(name, f"freeze-{name}.json")
        if frozen.is_file():
            f = json.loads(frozen.read_text())
            frozen_s = f"{sum(r['success'] for r in f)}/{len(f)}"
        else:
            frozen_s = "-"
        print(f"| {name} | {_frac(d['success'])} | {_frac(d['grasped'])} | {frozen_s} |")
    print()
    print("| larger set | against | what | both | baseline only | larger only | sign test p |")
    print("|---|---|---|---|---|---|---|")
    for name, d in new.items():
        for bname, b in base.items():
            seeds = d.index.intersection(b.index)
            if len(seeds) != len(d) or len(seeds) != len(b):
                raise SystemExit(f"{name} and {bname}: the test seeds differ")
            for what in ("success", "grasped"):
                x, y = b.loc[seeds, what].astype(bool), d.loc[seeds, what].astype(bool)
                only_b, only_s = int((x & ~y).sum()), int((~x & y).sum())
                p = sign_test(only_b, only_s)
                both = int((x & y).sum())
                print(f"| {name} | {bname} | {what} | {both} | {only_b} | {only_s} | {p:.3f} |")


if __name__ == "__main__":
    main()
