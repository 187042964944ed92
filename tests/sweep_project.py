"""A tiny DVC project for the sweep-flow tests (tests/test_sweep_flow.py): git + dvc init, this
repository's params (and conf/ with Hydra when this repository composes params.yaml that way), and
two cheap stages standing in for the pipeline: toy.py (as train: reads params.yaml, writes
metrics.json and a cached toy.model, logs an MLflow run with `pipeline.tracking.sweep_tags()`) and
judge.py (as evaluate: reads toy.model).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

TOY = """\
import json, os
import yaml
p = yaml.safe_load(open("params.yaml"))
score = p["seed"] * 10 + p["data"]["pair_gap"] + p["data"]["chunk_size"] / 100
metrics = {"policy": "toy", "scenario": "flat", "score": score, "seed": p["seed"],
           "omp_threads": int(os.environ.get("OMP_NUM_THREADS", "0"))}
json.dump(metrics, open("metrics.json", "w"))
open("toy.model", "w").write(repr(score))  # as train's policy file: cached, read downstream
os.makedirs("toy.lightning", exist_ok=True)  # as train's last.ckpt: beside the outputs, no output
open("toy.lightning/last.ckpt", "w").write(repr(score))
import mlflow
from pipeline.tracking import sweep_tags
mlflow.set_experiment("corract")
with mlflow.start_run(run_name="toy"):
    mlflow.set_tags({"kind": "toy", **sweep_tags()})
    mlflow.log_metric("score", score)
"""
JUDGE = """\
import json
json.dump({"judged": float(open("toy.model").read())}, open("judge.json", "w"))
"""


def run(cmd: list[str], cwd: Path) -> None:
    subprocess.run(cmd, cwd=cwd, check=True, capture_output=True, text=True)


def make_project(root: Path, stage_params: str = "[seed, data]") -> Path:
    """git + dvc init, the repository's params, one stage (toy.py) reading `stage_params`,
    committed."""
    root.mkdir(parents=True)
    run(["git", "init", "-q"], root)
    run(["git", "config", "user.email", "test@example.com"], root)
    run(["git", "config", "user.name", "test"], root)
    run([sys.executable, "-m", "dvc", "init", "-q"], root)
    from corract.sweep import hydra_config

    shutil.copyfile(REPO / "params.yaml", root / "params.yaml")
    if hydra_config(REPO) is not None:
        shutil.copytree(REPO / "conf", root / "conf")
        run([sys.executable, "-m", "dvc", "config", "hydra.enabled", "true"], root)
    (root / "toy.py").write_text(TOY)
    (root / "judge.py").write_text(JUDGE)
    (root / "dvc.yaml").write_text(
        "stages:\n  toy:\n"
        f"    cmd: {sys.executable} toy.py\n"
        f"    deps: [toy.py]\n    params: {stage_params}\n"
        "    outs: [toy.model]\n"
        "    metrics: [metrics.json: {cache: false}]\n"
        # as evaluate: reads the cached output of the stage before
        "  judge:\n"
        f"    cmd: {sys.executable} judge.py\n"
        "    deps: [judge.py, toy.model]\n    params: [inference]\n"
        "    metrics: [judge.json: {cache: false}]\n"
    )
    (root / ".gitignore").write_text(
        "/mlflow.db\n/mlartifacts/\n/results/sweeps/\n/results/sweep-logs/\n/toy.lightning\n"
    )
    run(["git", "add", "-A"], root)
    run(["git", "commit", "-qm", "tiny project"], root)
    return root


def mlflow_runs(project: Path, sweep_id: str):
    import mlflow

    from pipeline.flows import project_tracking_uri

    mlflow.set_tracking_uri(project_tracking_uri(project))
    return mlflow.search_runs(
        experiment_names=["corract"], filter_string=f"tags.`corract.sweep_id` = '{sweep_id}'"
    )
