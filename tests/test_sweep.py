"""Sweep grids (corract/sweep.py): validation against the project's params before anything runs,
points and their DVC overrides, the MLflow tags of a point, summaries across seeds."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pytest
import yaml

from corract.runner import RunnerSpec
from corract.schema import ConfigError
from corract.sweep import dvc_params, hydra_override, load_grid, point_metrics
from corract.sweep_summary import runs_frame, sweep_summary, t975
from pipeline.tracking import sweep_tags

REPO = Path(__file__).resolve().parents[1]


def write_grid(tmp_path: Path, body: dict, name: str = "g.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(body, sort_keys=False))
    return path


# ------------------------------------------------------------------------ the built-in grids
def test_builtin_grids_validate_against_the_repository_params() -> None:
    smoke = load_grid("smoke", REPO)
    assert smoke.profile == "smoke" and [p.overrides for p in smoke.points] == [
        {"seed": 0},
        {"seed": 1},
    ]
    assert smoke.points[0].set_args("smoke") == ["-S", "profile=smoke", "-S", "seed=0"]
    seeds = load_grid("seeds", REPO, check_points=False)
    assert seeds.profile == "cpu" and len(seeds.points) == 9
    assert seeds.targets == ("evaluate",)  # only the evaluations and what they need
    # one policy per point, the seed varying fastest: a sitting ends act's points first
    assert [p.overrides for p in seeds.points[:4]] == [
        {"eval.policies": ["act"], "train.seed": None},
        {"eval.policies": ["act"], "train.seed": 1},
        {"eval.policies": ["act"], "train.seed": 2},
        {"eval.policies": ["corract"], "train.seed": None},
    ]
    gap = load_grid(REPO / "sweeps" / "gap.yaml", REPO, check_points=False)
    assert [p.overrides["data.pair_gap"] for p in gap.points] == [1, 3, 5]
    assert gap.points[0].overrides["eval.policies"] == ["corract"]
    gap_std = load_grid("gap-standard", REPO, check_points=False)
    assert [p.overrides for p in gap_std.points] == [
        {"eval.policies": ["corract"], "eval.scenarios": ["standard"], "data.pair_gap": g}
        for g in (1, 3, 5)
    ]
    part = load_grid("seeds-standard", REPO, check_points=False)
    assert [p.overrides for p in part.points] == [
        {"eval.policies": ["act", "corract"], "eval.scenarios": ["standard"], "train.seed": s}
        for s in (None, 1, 2)
    ]
    assert part.runner.workers == 2 and part.targets == ("evaluate",)


def test_a_points_metrics_leave_out_the_baselines_files_it_did_not_write() -> None:
    shown = {
        "models/act.json": {"policy": "act", "val_loss": 0.1},
        "models/dp.json": {"policy": "dp", "val_loss": 0.3},
        "results/eval/act-standard/metrics.json": {"policy": "act", "scenario": "standard"},
        "results/eval/act-low_light/metrics.json": {"policy": "act", "scenario": "low_light"},
        "results/eval/dp-standard/metrics.json": {"policy": "dp", "scenario": "standard"},
        "results/limits.json": {"j1": 0.2},
    }
    point = {"eval.policies": ["act"], "eval.scenarios": ["standard"], "train.seed": 1}
    assert sorted(point_metrics(shown, point)) == [
        "models/act.json",
        "results/eval/act-standard/metrics.json",
        "results/limits.json",
    ]
    assert point_metrics(shown, {"train.seed": 1}) == shown  # every stage ran: every file is its


def test_ids_are_stable_and_names_follow_the_content(tmp_path: Path) -> None:
    body = {"name": "t", "profile": "smoke", "grid": {"seed": [0, 1]}}
    a = load_grid(write_grid(tmp_path, body), REPO, check_points=False)
    b = load_grid(write_grid(tmp_path, body, "copy.yaml"), REPO, check_points=False)
    assert a.sweep_id == b.sweep_id and a.sweep_id.startswith("t-")
    assert [p.exp_name for p in a.points] == [p.exp_name for p in b.points]
    # one more seed: a new sweep, but the points it shares keep their experiments
    body["grid"]["seed"] = [0, 1, 2]
    c = load_grid(write_grid(tmp_path, body), REPO, check_points=False)
    assert c.sweep_id != a.sweep_id
    assert [p.exp_name for p in c.points[:2]] == [p.exp_name for p in a.points]


def test_product_order_fixed_first_last_key_fastest(tmp_path: Path) -> None:
    body = {
        "name": "t",
        "profile": "smoke",
        "fixed": {"train.epochs": 2},
        "grid": {"seed": [0, 1], "inference.agg_k": [0.01, 0.1]},
    }
    s = load_grid(write_grid(tmp_path, body), REPO, check_points=False)
    assert [tuple(p.overrides.values()) for p in s.points] == [
        (2, 0, 0.01),
        (2, 0, 0.1),
        (2, 1, 0.01),
        (2, 1, 0.1),
    ]
    assert s.swept == ("seed", "inference.agg_k")


def test_hydra_override_values() -> None:
    assert hydra_override("a.b", 3) == "a.b=3"
    assert hydra_override("a", 1e-4) == "a=0.0001"
    assert hydra_override("a", True) == "a=true"
    assert hydra_override("a", None) == "a=null"
    assert hydra_override("a", "it's") == "a='it\\'s'"
    assert hydra_override("a", ["x", 1]) == "a=['x',1]"


def test_overrides_reach_params_as_dvc_writes_them() -> None:
    point = load_grid("seeds", REPO, check_points=False).points[1]
    mapping = dvc_params(REPO, point.set_args("cpu")[1::2])
    assert mapping["train"]["seed"] == 1 and mapping["profile"] == "cpu"
    assert mapping["eval"]["policies"] == ["act"]


# ---------------------------------------------------------------------------- bad grids
@pytest.mark.parametrize(
    ("body", "message"),
    [
        ({"name": "t", "grid": {"data.pair_gapp": [1, 3]}}, r"grid.data.pair_gapp: no such key.*"),
        ({"name": "t", "grid": {"seed": []}}, r"grid.seed: empty list"),
        ({"name": "t", "grid": {}}, r"grid: empty"),
        ({"name": "t", "grid": {"data.pair_gap": [1, "three"]}}, r"pair_gap\[1\]: expected an int"),
        ({"name": "t", "grid": {"inference.temporal_agg": [1]}}, r"expected true or false"),
        ({"name": "t", "grid": {"data": [1]}}, r"grid.data\[0\]: expected a key inside"),
        ({"name": "t", "grid": {"seed": 3}}, r"grid.seed: Input should be a valid list"),
        ({"name": "t", "grid": {"seed": [0]}, "seeds": 1}, r"seeds: Extra inputs"),
        ({"name": "t", "profile": "huge", "grid": {"seed": [0]}}, r"profile: no profile 'huge'"),
        ({"name": "t", "grid": {"profile": ["smoke"]}}, r"top-level `profile:`"),
        ({"name": "t", "fixed": {"seed": 1}, "grid": {"seed": [0]}}, r"in both fixed and grid"),
        ({"name": "t", "grid": {"seed": [0, 0]}}, r"repeated value"),
        ({"name": "a b", "grid": {"seed": [0]}}, r"name: expected letters"),
        ({"name": "t", "runner": {"kind": "slurm"}, "grid": {"seed": [0]}}, r"runner.kind"),
        ({"name": "t", "policies": ["acts"], "grid": {"seed": [0]}}, r"policies: unknown"),
        # the right type but out of range: caught by composing the point and building Params
        ({"name": "t", "grid": {"data.pair_gap": [1, 0]}}, r"point 1 .*pair_gap must be"),
    ],
)
def test_bad_grid_is_a_clear_error(tmp_path: Path, body: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_grid(write_grid(tmp_path, body), REPO)


def test_missing_grid_names_the_builtin_ones(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"built-in grids: .*seeds"):
        load_grid("nope", REPO)


def test_hydra_projects_validate_against_the_composition(tmp_path: Path) -> None:
    """With hydra.enabled, the keys and types are those of conf/ composed for the profile."""
    (tmp_path / ".dvc").mkdir()
    (tmp_path / ".dvc" / "config").write_text("[hydra]\n    enabled = true\n")
    conf = tmp_path / "conf"
    (conf / "profile").mkdir(parents=True)
    (conf / "config.yaml").write_text(
        "defaults:\n  - _self_\n  - profile: cpu\nprofile: ???\nseed: 0\ndata: {pair_gap: 1}\n"
    )
    for name, extra in (("cpu", ""), ("smoke", "data: {pair_gap: 2}\n")):
        (conf / "profile" / f"{name}.yaml").write_text(
            f"# @package _global_\nprofile: {name}\n{extra}"
        )
    good = write_grid(tmp_path, {"name": "t", "profile": "smoke", "grid": {"seed": [0, 1]}})
    s = load_grid(good, tmp_path, check_points=False)
    assert dvc_params(tmp_path, ["profile=smoke"])["data"]["pair_gap"] == 2
    assert dvc_params(tmp_path, s.points[1].set_args("smoke")[1::2])["seed"] == 1
    with pytest.raises(ConfigError, match="no profile 'paper'; available: \\['cpu', 'smoke'\\]"):
        load_grid(write_grid(tmp_path, {"name": "t", "profile": "paper", "grid": {"seed": [0]}}),
                  tmp_path, check_points=False)  # fmt: skip
    with pytest.raises(ConfigError, match=r"data.chunk: no such key.*known here: pair_gap"):
        load_grid(write_grid(tmp_path, {"name": "t", "grid": {"data.chunk": [1]}}), tmp_path,
                  check_points=False)  # fmt: skip


# ------------------------------------------------------------------------- MLflow tags
def test_sweep_tags_from_the_environment() -> None:
    assert sweep_tags({}) == {}
    point = load_grid("gap", REPO, check_points=False).points[2]
    env = {"CORRACT_SWEEP_ID": "gap-x", "CORRACT_SWEEP_POINT": point.env_json("gap-x")}
    tags = sweep_tags(env)
    assert tags["corract.sweep_id"] == "gap-x"
    assert tags["corract.sweep_point"] == point.key
    assert tags["corract.sweep_exp"] == point.exp_name
    assert tags["corract.sweep.data.pair_gap"] == "5"
    assert json.loads(tags["corract.sweep.eval.policies"]) == ["corract"]
    with pytest.raises(ValueError, match="CORRACT_SWEEP_POINT: not JSON"):
        sweep_tags({"CORRACT_SWEEP_ID": "x", "CORRACT_SWEEP_POINT": "{"})


# ---------------------------------------------------------------------------- summaries
def test_t_quantiles() -> None:
    assert t975(2) == pytest.approx(4.3027, abs=1e-4)
    assert t975(60) == pytest.approx(2.0003, abs=1e-3)
    assert t975(1000) == pytest.approx(1.9623, abs=1e-3)
    assert math.isnan(t975(0))


def test_sweep_summary_across_seeds_per_policy_and_scenario() -> None:
    rows = []
    for seed, (a, b) in enumerate([(0.5, 0.1), (0.7, 0.2), (0.9, 0.3)]):
        for policy, value in (("act", a), ("corract", b)):
            rows.append(
                {
                    "tags.policy": policy,
                    "tags.scenario": "standard",
                    "tags.corract.sweep.seed": str(seed),
                    "tags.corract.sweep.eval.policies": '["act", "corract"]',  # fixed: no group
                    "metrics.success_rate": value,
                    "metrics.episodes": 20,
                }
            )
    out = sweep_summary(pd.DataFrame(rows))
    assert list(out.columns) == [
        "policy", "scenario", "metric", "n", "mean", "std", "ci95_low", "ci95_high",
    ]  # fmt: skip
    act = out[(out.policy == "act") & (out.metric == "success_rate")].iloc[0]
    assert act.n == 3 and act["mean"] == pytest.approx(0.7) and act["std"] == pytest.approx(0.2)
    half = 4.3027 * 0.2 / math.sqrt(3)
    assert act.ci95_low == pytest.approx(0.7 - half, abs=1e-4)
    assert act.ci95_high == pytest.approx(0.7 + half, abs=1e-4)
    episodes = out[(out.policy == "corract") & (out.metric == "episodes")].iloc[0]
    assert episodes["std"] == 0.0 and episodes.ci95_low == 20.0


def test_sweep_summary_groups_by_the_other_swept_keys() -> None:
    manifest = {
        "sweep_id": "gap-1",
        "swept": ["data.pair_gap", "seed"],
        "points": [
            {
                "key": f"k{gap}{seed}",
                "exp_name": f"gap-k{gap}{seed}",
                "overrides": {"data.pair_gap": gap, "seed": seed},
                "metrics": {
                    "results/eval/corract-standard/metrics.json": {
                        "policy": "corract",
                        "scenario": "standard",
                        "success_rate": gap / 10 + seed / 100,
                        "success_ci95": [0.0, 1.0],  # not a number: left out
                    },
                    "models/corract.json": {"policy": "corract", "train_loss": 1.0},
                },
            }
            for gap in (1, 3)
            for seed in (0, 1)
        ],
    }
    df = runs_frame(manifest)
    assert len(df) == 8
    out = sweep_summary(df)
    rate = out[out.metric == "success_rate"].sort_values("data.pair_gap")
    assert list(rate["data.pair_gap"]) == [1, 3]
    assert list(rate.n) == [2, 2]
    assert list(rate["mean"]) == pytest.approx([0.105, 0.305])
    loss = out[out.metric == "train_loss"]
    assert set(loss.scenario) == {""} and list(loss.n) == [2, 2]
    assert "success_ci95" not in set(out.metric)


def test_points_sharing_this_machine_split_its_cores() -> None:
    assert RunnerSpec("threads", workers=2).point_threads(cpus=2) == 1
    assert RunnerSpec("processes", workers=3).point_threads(cpus=8) == 2
    assert RunnerSpec("threads", workers=4).point_threads(cpus=2) == 1  # never below 1
    assert RunnerSpec("dask", workers=4).point_threads(cpus=16) == 4  # a LocalCluster, here
    assert RunnerSpec("threads", workers=1).point_threads(cpus=8) is None  # torch's default
    assert RunnerSpec("dask", workers=4, address="tcp://10.0.0.2:8786").point_threads(8) is None


def test_a_points_environment_carries_its_threads_unless_the_user_set_them(monkeypatch) -> None:
    from pipeline.flows import SWEEP_ID_ENV, point_env

    point = load_grid(REPO / "sweeps" / "smoke.yaml", REPO, check_points=False).points[0]
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    env = point_env(point, "sw-1", "sqlite:///x.db", threads=3)
    assert (env["OMP_NUM_THREADS"], env["MKL_NUM_THREADS"]) == ("3", "3")
    assert env[SWEEP_ID_ENV] == "sw-1" and env["MLFLOW_TRACKING_URI"] == "sqlite:///x.db"
    assert "OMP_NUM_THREADS" not in point_env(point, "sw-1")
    monkeypatch.setenv("OMP_NUM_THREADS", "7")
    assert point_env(point, "sw-1", threads=3)["OMP_NUM_THREADS"] == "7"


def test_the_summary_command_aggregates_over_train_seed(tmp_path: Path, monkeypatch) -> None:
    """`corract sweep summary ID` of a `train.seed` sweep (sweeps/seeds*.yaml): one row per policy
    and metric over the three seeds, not one per seed (stop 40: the command's default named
    `seed` alone)."""
    from typer.testing import CliRunner

    from pipeline.cli import app

    points = [
        {
            "key": f"k{i}",
            "exp_name": f"seeds-k{i}",
            "status": "ran",
            "overrides": {"eval.policies": ["act"], "train.seed": seed},
            "metrics": {
                "results/eval/act-standard/metrics.json": {
                    "policy": "act",
                    "scenario": "standard",
                    "success_rate": rate,
                }
            },
        }
        for i, (seed, rate) in enumerate(((None, 0.65), (1, 0.8), (2, 0.6)))
    ]
    (tmp_path / "results" / "sweeps").mkdir(parents=True)
    manifest = {"sweep_id": "seeds-t", "swept": ["train.seed"], "points": points}
    (tmp_path / "results" / "sweeps" / "seeds-t.json").write_text(json.dumps(manifest))
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "summary.csv"
    res = CliRunner().invoke(app, ["sweep", "summary", "seeds-t", "--csv", str(out)])
    assert res.exit_code == 0, res.output
    (row,) = pd.read_csv(out).query("metric == 'success_rate'").itertuples()
    assert row.n == 3 and math.isclose(row.mean, (0.65 + 0.8 + 0.6) / 3)
