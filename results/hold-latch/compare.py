"""Stop 37's trainings with the learned hold against the same recipe without it: strict success,
grasps and stops on the same 50 test seeds, and sign tests on the discordant seeds.

    PYTHONPATH=. python results/hold-latch/compare.py

Rows: stop 35's act-gchm-d100 (`results/act-demos/`), stop 36's act-gchm-halt-d100 (two training
seeds) and corract-gchm-d150 (`results/hold-recipe/`), then each evaluation folder of this one
(`NAME-standard/`).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

HERE = Path(__file__).resolve().parent
RECIPE = HERE.parent / "hold-recipe"
BASE = ("act-gchm-halt-d100", "act-gchm-halt-d100-s1", "corract-gchm-d150")
NEW = ("act-hold-halt-d100", "corract-hold-halt-d100", "act-hold-halt-d100-s1", "act-hold-d100")

# stop 36's readers of an evaluation folder (its folder name is not a module name)
_spec = importlib.util.spec_from_file_location("hold_recipe_compare", RECIPE / "compare.py")
_recipe = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_recipe)


def main() -> None:
    base = {"act-gchm-d100": _recipe._eval(RECIPE.parent / "act-demos" / "act-gchm-d100-standard")}
    base.update({n: _recipe._eval(RECIPE / f"{n}-standard") for n in BASE})
    new = {
        n: _recipe._eval(HERE / f"{n}-standard") for n in NEW if (HERE / f"{n}-standard").is_dir()
    }
    _recipe.report(base, new)


if __name__ == "__main__":
    main()
