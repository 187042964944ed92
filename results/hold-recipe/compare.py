"""Stop 36's trainings of the hold recipe against stop 35's: strict success, grasps and stops on
the same 50 test seeds, and sign tests on the discordant seeds.

    PYTHONPATH=. python results/hold-recipe/compare.py

Rows: stop 35's act-e6-d150 and act-gchm-d100 (`results/act-demos/`), and each evaluation folder of
this one (`NAME-standard/`). "Stopped": the held target came to rest (`stopped`).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from corract.metrics import wilson_interval
from results.shift.compare import sign_test

HERE = Path(__file__).resolve().parent
DEMOS = HERE.parent / "act-demos"
NEW = ("act-gchm-d150", "corract-gchm-d150", "act-gchm-halt-d100", "act-gchm-halt-d100-s1")


def _eval(d: Path) -> pd.DataFrame:
    e = pd.read_parquet(d / "episodes.parquet").set_index("seed").sort_index()
    return pd.DataFrame(
        {
            "success": e["success"].astype(bool),
            "grasped": e["ever_grasped"].astype(bool),
            "stopped": e["stopped"].astype(bool),
            "masd_j2": e["masd_j2"],
        }
    )


def _frac(s: pd.Series) -> str:
    k, n = int(s.sum()), len(s)
    lo, hi = wilson_interval(k, n)
    return f"{k}/{n} [{100 * lo:.1f}, {100 * hi:.1f}]"


def report(base: dict[str, pd.DataFrame], new: dict[str, pd.DataFrame]) -> None:
    """Print the table of every row, then each new row's sign tests against every other."""
    rows = {**base, **new}
    print("| policy | strict [95% Wilson] | grasped | stopped | MASD J2 mean (rad/s^2) |")
    print("|---|---|---|---|---|")
    for name, d in rows.items():
        print(
            f"| {name} | {_frac(d['success'])} | {int(d['grasped'].sum())} | "
            f"{int(d['stopped'].sum())} | {d['masd_j2'].mean():.3f} |"
        )
    print()
    print("| policy | against | both | against only | policy only | sign test p |")
    print("|---|---|---|---|---|---|")
    for name, d in new.items():
        for bname, b in rows.items():
            if bname == name:
                continue
            if not d.index.equals(b.index):
                raise SystemExit(f"{name} and {bname}: the test seeds differ")
            x, y = b["success"], d["success"]
            only_b, only_d = int((x & ~y).sum()), int((y & ~x).sum())
            print(
                f"| {name} | {bname} | {int((x & y).sum())} | {only_b} | {only_d} | "
                f"{sign_test(only_b, only_d):.3g} |"
            )


def main() -> None:
    base = {n: _eval(DEMOS / f"{n}-standard") for n in ("act-e6-d150", "act-gchm-d100")}
    new = {n: _eval(HERE / f"{n}-standard") for n in NEW if (HERE / f"{n}-standard").is_dir()}
    report(base, new)


if __name__ == "__main__":
    main()
