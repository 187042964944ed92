"""README "Adding a scenario": one registry entry and its params line are all a scenario needs.

In a temporary copy of the repository (its tracked files; the repository itself is left as it
was) the test adds a throwaway scenario, `brisk` (`standard` with a faster target), the way the
README says: a module in sim/scenarios/ and its import line in sim/scenarios/__init__.py, then
`corract params use smoke --set 'eval.scenarios=[standard,brisk]'`. Every command runs in the
copy, on the copy's code (PYTHONPATH), and checks one promise:

- `dvc stage list`: an `evaluate@<policy>-brisk` stage for every policy of `eval.policies`, and
  none before the params line (the registry entry alone adds no stage);
- the copy's own registry-parametrized env tests (tests/sim/test_env.py) run `check_env`,
  determinism and pickling on `brisk` and pass;
- `corract eval --policy expert --scenario brisk` (the scripted expert through the closed loop)
  then `corract report` (the report stage's command, without MLflow): a `brisk` row in the success
  and oscillation tables (CSV and Markdown) and in summary.json, without paper numbers, and
  `brisk` among the missing evaluations of every policy of `eval.policies`.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

from bench.smoke_repro import copy_env, copy_repository, repository_state, run

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
NAME = "brisk"
MODULE = '''"""`brisk`: `standard` with a faster target (throwaway, tests/test_add_scenario.py)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from sim.config import SimConfig
from sim.scenarios.base import EpisodeStart, Scenario, register


@dataclass(frozen=True)
class BriskParams:
    speed_range: tuple[float, float] = (0.014, 0.016)  # m/s (standard: sim.target_speed_range)


@register("brisk")
class Brisk(Scenario):
    Params = BriskParams

    def start(self, config: SimConfig, rng: np.random.Generator, cell: int | None) -> EpisodeStart:
        faster = dataclasses.replace(config, target_speed_range=self.params.speed_range)
        return super().start(faster, rng, cell)
'''
IMPORTS = "from sim.scenarios import (  # noqa: F401  (register)\n"


def _evaluate_stages(copy: Path, env: dict) -> set[str]:
    names = run(["dvc", "stage", "list", "--name-only"], copy, env).split()
    return {n for n in names if n.startswith("evaluate@")}


@pytest.fixture(scope="module")
def copy(tmp_path_factory) -> tuple[Path, dict, dict]:
    """The copy with `brisk` added and a smoke params.yaml listing it; its environment; and its
    stages before the params line. The repository must be left as it was."""
    before = repository_state()
    copy = copy_repository(tmp_path_factory.mktemp("add_scenario") / "repo")
    env = {**copy_env(copy), "OMP_NUM_THREADS": "1"}

    # the registry entry: the module and its import line
    (copy / "sim" / "scenarios" / f"{NAME}.py").write_text(MODULE)
    init = copy / "sim" / "scenarios" / "__init__.py"
    text = init.read_text()
    assert text.count(IMPORTS) == 1, "sim/scenarios/__init__.py: the import block moved"
    init.write_text(text.replace(IMPORTS, f"{IMPORTS}    {NAME},\n"))
    stages_before = _evaluate_stages(copy, env)  # the repository's params.yaml, without brisk

    # the params line
    run(
        ["corract", "params", "use", "smoke", "--set", f"eval.scenarios=[standard,{NAME}]"],
        copy,
        env,
    )
    params = yaml.safe_load((copy / "params.yaml").read_text())
    assert params["eval"]["scenarios"] == ["standard", NAME]
    yield copy, env, {"params": params, "stages_before": stages_before}
    assert repository_state() == before  # nothing in the repository was modified or written


def test_the_params_line_gives_evaluate_stages(copy) -> None:
    root, env, ctx = copy
    policies = ctx["params"]["eval"]["policies"]
    assert policies
    assert not {s for s in ctx["stages_before"] if s.endswith(f"-{NAME}")}
    stages = _evaluate_stages(root, env)
    assert {f"evaluate@{p}-{NAME}" for p in policies} <= stages
    assert {f"evaluate@{p}-standard" for p in policies} <= stages
    assert not {s for s in stages if not s.endswith(("-standard", f"-{NAME}"))}


def test_the_registry_parametrized_env_tests_cover_it(copy) -> None:
    root, env, _ = copy
    out = run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "-rA",
            "tests/sim/test_env.py",
            "-k",
            NAME,
        ],
        root,
        env,
    )
    for test in ("test_check_env", "test_determinism_same_seed_same_observations"):
        assert f"PASSED tests/sim/test_env.py::{test}[{NAME}]" in out, out
    assert f"PASSED tests/sim/test_env.py::test_pickle_recreates_an_equal_env[{NAME}]" in out
    assert re.search(r"\b3 passed\b", out), out


def test_the_report_gets_a_row(copy) -> None:
    root, env, ctx = copy
    run(
        [
            "corract",
            "eval",
            "--policy",
            "expert",
            "--scenario",
            NAME,
            "--episodes",
            "1",
            "--workers",
            "1",
            "--no-track",
            "--out",
            f"results/eval/expert-{NAME}",
        ],
        root,
        env,
    )
    metrics = json.loads(
        (root / "results" / "eval" / f"expert-{NAME}" / "metrics.json").read_text()
    )
    assert (metrics["scenario"], metrics["profile"], metrics["episodes"]) == (NAME, "smoke", 1)

    report = root / "results" / "report"
    run(
        ["corract", "report", "--eval-dir", "results/eval", "--out", str(report), "--no-mlflow"],
        root,
        env,
    )
    for table in ("success", "oscillation"):
        rows = pd.read_csv(report / f"{table}.csv")
        row = rows[(rows.scenario == NAME) & (rows.policy == "expert")]
        assert len(row) == 1, rows
        assert int(row.episodes.iloc[0]) == 1
        paper = "paper_success_pct" if table == "success" else "paper_masd"
        assert row[paper].isna().all()  # the paper has no number for it
        md = (report / f"{table}.md").read_text()
        assert re.search(rf"^\| {NAME} \| expert \| 1 \|", md, re.MULTILINE), md
    summary = json.loads((report / "summary.json").read_text())
    assert summary["results"]["expert"][NAME]["episodes"] == 1
    for p in ctx["params"]["eval"]["policies"]:  # expected by eval.policies x eval.scenarios
        assert re.search(rf"\b{p} on [^;]*\b{NAME}\b", summary["missing"]), summary["missing"]
