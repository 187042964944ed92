"""Stop 39's cpu profile (2,000 steps) against stop 37's 3,448-step trainings of the same recipe:
strict success, grasps and stops on the same 50 test seeds of `standard`, and sign tests.

    PYTHONPATH=. python results/steps2000/compare.py

Each 2,000-step policy's 50 rows are the pipeline's 20 (`results/eval/<policy>-standard/` of stop
39's `make repro`, seeds 100000-100019, copied to `<policy>-pipeline20/` since DVC outputs are not
in git) and this folder's 30 (`<policy>-std30/`, seeds 100020-100049, the same `corract
eval` of the same policy file with `--seed 100020 --episodes 30`; an episode's row depends only
on its seed, not on the worker count or the order, which tests/test_evaluate.py checks). The
3,448-step rows are `results/hold-latch/<name>-standard/` (stop 37; the pipeline of stop 38
retrained those two policies bit for bit).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pandas as pd

HERE = Path(__file__).resolve().parent
RESULTS = HERE.parent
LATCH = RESULTS / "hold-latch"
STEPS3448 = {"act-3448": "act-hold-halt-d100", "corract-3448": "corract-hold-halt-d100"}

_spec = importlib.util.spec_from_file_location(
    "hold_recipe_compare", RESULTS / "hold-recipe" / "compare.py"
)
_recipe = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_recipe)


def fifty(policy: str) -> pd.DataFrame:
    """The 2,000-step policy's 50 rows: the pipeline's 20, then the 30 of this folder."""
    rows = pd.concat(
        [
            _recipe._eval(HERE / f"{policy}-pipeline20"),
            _recipe._eval(HERE / f"{policy}-std30"),
        ]
    ).sort_index()
    if rows.index.has_duplicates or len(rows) != 50:
        raise SystemExit(f"{policy}: expected 50 distinct seeds, got {len(rows)}")
    return rows


def main() -> None:
    base = {name: _recipe._eval(LATCH / f"{d}-standard") for name, d in STEPS3448.items()}
    new = {f"{p}-2000": fifty(p) for p in ("act", "corract", "dp")}
    _recipe.report(base, new)


if __name__ == "__main__":
    main()
