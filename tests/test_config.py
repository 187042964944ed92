"""conf/ -> params.yaml -> typed config: one Hydra composition; errors that name the key."""

from __future__ import annotations

import configparser
import copy
import dataclasses
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from corract.compose import available_profiles, compose_params, params_yaml_text, write_params
from corract.config import DEFAULT_CONF, DEFAULT_PARAMS, Params, load_params, resolve
from corract.schema import ConfigError, build

PROFILES = available_profiles()


@pytest.fixture(scope="module")
def raw() -> dict:
    return yaml.safe_load(DEFAULT_PARAMS.read_text())


def test_the_three_profiles_are_there() -> None:
    assert set(PROFILES) >= {"smoke", "cpu", "paper"}


@pytest.mark.parametrize("profile", PROFILES)
def test_every_profile_composes(profile: str) -> None:
    p = compose_params(profile)
    assert p.profile == profile  # each profile file records its own name
    assert p.sim.physics_hz % p.sim.control_hz == 0
    assert set(p.policy) >= {"act", "corract", "dp"}


def test_profiles_change_sizes() -> None:
    smoke, paper = compose_params("smoke"), compose_params("paper")
    assert (paper.sim.image_height, paper.sim.image_width) == (480, 640)
    assert smoke.sim.image_height < paper.sim.image_height
    assert smoke.data.episodes < paper.data.episodes


def _body(text: str) -> str:
    return "".join(line for line in text.splitlines(True) if not line.startswith("#"))


def test_params_yaml_is_the_composition_of_its_profile() -> None:
    """params.yaml is generated: it must be what `corract params use PROFILE` writes today for
    the profile it records (cpu as committed; edit conf/, then recompose), header comment aside
    (`dvc exp run` writes it without one)."""
    current = DEFAULT_PARAMS.read_text()
    profile = yaml.safe_load(current)["profile"]
    text, params = params_yaml_text(profile)
    assert _body(current) == _body(text), (
        f"params.yaml differs from conf/ at profile {profile}: recompose it with `corract params "
        f"use {profile}` (or, holding an experiment's -S overrides, restore it)"
    )
    assert "profiles" not in yaml.safe_load(text)
    assert dataclasses.replace(load_params(), source="") == dataclasses.replace(params, source="")


def test_dvc_composes_exactly_what_corract_writes(tmp_path: Path) -> None:
    """`dvc exp run -S ...` (hydra enabled in .dvc/config, conf/config.yaml) writes the same
    params.yaml, header aside, as `corract params use`: one composition rule."""
    from dvc.utils.hydra import compose_and_dump

    dvc_config = configparser.ConfigParser()
    dvc_config.read(".dvc/config")
    assert dvc_config.getboolean("hydra", "enabled")
    assert dvc_config.get("hydra", "config_dir", fallback="conf") == str(DEFAULT_CONF)
    assert dvc_config.get("hydra", "config_name", fallback="config") == "config"
    overrides = ["profile=smoke", "train.epochs=3", "data.episodes=2"]
    out = tmp_path / "params.yaml"
    compose_and_dump(out, str(DEFAULT_CONF.resolve()), None, "config", str(tmp_path), overrides)
    ours, params = params_yaml_text(None, overrides)
    assert out.read_text() == _body(ours)
    assert (params.profile, params.train.epochs, params.data.episodes) == ("smoke", 3, 2)


def test_a_set_key_wins_over_the_profile() -> None:
    """`dvc exp run -S train.epochs=2` under cpu (which sets 10 epochs) trains 2 epochs."""
    assert compose_params("cpu").train.epochs == 10
    assert compose_params(None, ["train.epochs=2"]).train.epochs == 2
    p = compose_params(None, ["profile=smoke", "train.epochs=2"])
    assert (p.profile, p.train.epochs, p.sim.image_height) == ("smoke", 2, 48)


@pytest.mark.parametrize("profile", PROFILES)
def test_conf_lists_every_schema_key(profile: str) -> None:
    """Every key the schema knows is in the composed file, so `-S key=value` can set any of them
    (Hydra refuses a key it does not have) and DVC sees every value a stage reads."""
    from omegaconf import OmegaConf

    from corract.compose import compose_config

    raw = OmegaConf.to_container(compose_config(profile))
    params = compose_params(profile)
    missing = []

    def walk(where: str, obj, node) -> None:
        for f in dataclasses.fields(obj):
            if not f.init:
                continue
            if not isinstance(node, dict) or f.name not in node:
                missing.append(f"{where}.{f.name}")
            elif dataclasses.is_dataclass(getattr(obj, f.name)):
                walk(f"{where}.{f.name}", getattr(obj, f.name), node[f.name])

    for f in dataclasses.fields(Params):
        value = getattr(params, f.name)
        if dataclasses.is_dataclass(value):
            walk(f.name, value, raw.get(f.name))
    for name, cfg in params.policy.items():
        walk(f"policy.{name}", cfg, raw["policy"].get(name))
    for name, recipe in params.train.recipe.items():
        walk(f"train.recipe.{name}", recipe, raw["train"]["recipe"].get(name))
    assert not missing, f"conf/config.yaml lacks {missing}"


def test_load_params_reads_a_resolved_file_as_is(tmp_path: Path) -> None:
    out = tmp_path / "p.yaml"
    written = write_params(out, "smoke", ["train.epochs=2"])
    assert out.read_text().startswith("# GENERATED")
    loaded = load_params(out)
    assert loaded == written and loaded.source == str(out)
    assert (loaded.profile, loaded.train.epochs) == ("smoke", 2)


def test_a_bad_override_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "p.yaml"
    out.write_text("untouched")
    with pytest.raises(ConfigError, match=r"Could not override 'train.epoch'"):
        write_params(out, "cpu", ["train.epoch=3"])
    with pytest.raises(ConfigError, match=r"train.epochs: expected an integer, got 'many'"):
        write_params(out, "cpu", ["train.epochs=many"])
    with pytest.raises(ConfigError, match=r"no profile 'huge'; available: \['cpu', 'paper'"):
        write_params(out, "huge")
    assert out.read_text() == "untouched"
    assert [p.name for p in tmp_path.iterdir()] == ["p.yaml"]


def test_the_old_mechanisms_are_errors_that_point_to_the_new(raw: dict, monkeypatch) -> None:
    old = copy.deepcopy(raw)
    old["profiles"] = {"smoke": {}}
    with pytest.raises(ConfigError, match=r"profiles: no longer read.*corract params use"):
        resolve(old, source="p.yaml")
    monkeypatch.setenv("CORRACT_PROFILE", "smoke")
    with pytest.raises(ConfigError, match=r"CORRACT_PROFILE is set but no longer read"):
        load_params()


def test_unknown_key_names_the_key(raw: dict) -> None:
    bad = copy.deepcopy(raw)
    bad["data"]["episods"] = 3
    with pytest.raises(ConfigError, match=r"data: unknown key\(s\) \['episods'\]"):
        resolve(bad, source="p.yaml")


def test_bad_type_names_key_and_expectation(raw: dict) -> None:
    bad = copy.deepcopy(raw)
    bad["sim"]["control_hz"] = "fast"
    with pytest.raises(ConfigError, match=r"p.yaml: sim.control_hz: expected an integer"):
        resolve(bad, source="p.yaml")


def test_bad_value_is_caught_by_post_init(raw: dict) -> None:
    bad = copy.deepcopy(raw)
    bad["sim"]["control_hz"] = 7  # 240 is not a multiple of 7
    with pytest.raises(ConfigError, match="sim: physics_hz"):
        resolve(bad, source="p.yaml")
    bad = copy.deepcopy(raw)
    bad["eval"]["max_cells"] = 0
    with pytest.raises(ConfigError, match="eval: max_cells must be at least 1"):
        resolve(bad, source="p.yaml")


def test_bad_profile_and_literal(raw: dict) -> None:
    bad = copy.deepcopy(raw)
    bad["profile"] = None
    with pytest.raises(ConfigError, match="profile: expected the name of the profile"):
        resolve(bad)
    bad = copy.deepcopy(raw)
    bad["inference"]["agg_convention"] = "newest"
    with pytest.raises(
        ConfigError, match=r"inference.agg_convention: expected one of 'paper', 'act'"
    ):
        resolve(bad)


def test_unknown_policy_and_section(raw: dict) -> None:
    bad = copy.deepcopy(raw)
    bad["policy"]["vla"] = {}
    with pytest.raises(ConfigError, match=r"unknown polic\(ies\) \['vla'\]"):
        resolve(bad)
    bad = copy.deepcopy(raw)
    bad["optimiser"] = {}
    with pytest.raises(ConfigError, match="unknown top-level key"):
        resolve(bad)


def test_missing_file_is_clear(tmp_path) -> None:
    with pytest.raises(ConfigError, match="params file not found"):
        load_params(tmp_path / "nope.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("sim: [unclosed")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_params(broken)


def test_params_cli_shows_and_writes(tmp_path: Path) -> None:
    import json

    from pipeline.cli import app

    runner = CliRunner()
    res = runner.invoke(app, ["params", "--profile", "smoke", "--set", "train.epochs=2"])
    assert res.exit_code == 0, res.output
    shown = json.loads(res.output)
    assert (shown["profile"], shown["train"]["epochs"]) == ("smoke", 2)
    out = tmp_path / "params.yaml"
    res = runner.invoke(app, ["params", "use", "paper", "-S", "seed=3", "--out", str(out)])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["params", "show", "--params", str(out)])
    assert res.exit_code == 0, res.output
    shown = json.loads(res.output)
    assert (shown["profile"], shown["seed"], shown["sim"]["image_height"]) == ("paper", 3, 480)


def test_cli_reports_config_error_and_exits_nonzero(monkeypatch) -> None:
    import subprocess
    import sys

    monkeypatch.setenv("CORRACT_PROFILE", "smoke")
    out = subprocess.run(
        [sys.executable, "-m", "pipeline.cli", "params"], capture_output=True, text=True
    )
    assert out.returncode == 2
    assert "CORRACT_PROFILE is set but no longer read" in out.stderr
    assert "Traceback" not in out.stderr


def test_dvc_stage_params_exist_in_params_yaml(raw: dict) -> None:
    """DVC fails a stage whose params key is missing from params.yaml."""
    dvc = yaml.safe_load(Path("dvc.yaml").read_text())
    for name, stage in dvc["stages"].items():
        for key in stage.get("params", []):
            node = raw
            for part in key.split("."):
                if "${" in part:  # a matrix item: checked through the policy registry
                    break
                assert isinstance(node, dict) and part in node, f"dvc.yaml {name}: params {key}"
                node = node[part]


def test_recipes_default_to_the_registered_reference_recipes(raw: dict) -> None:
    """conf/config.yaml's recipes are the methods' reference recipes registered with each policy
    (one fact, written in both places for the reader: they must agree), and a params file naming
    none gets them."""
    from corract.policies.registry import policy_recipe, registered_policies

    top = compose_params("paper")  # the paper profile keeps the reference recipes
    bare = copy.deepcopy(raw)
    del bare["train"]["recipe"]
    plain = resolve(bare)
    for name in registered_policies():
        assert top.train.recipe_for(name) == policy_recipe(name), name
        assert plain.train.recipe_for(name) == policy_recipe(name), name


def test_recipe_errors_name_the_key(raw: dict) -> None:
    bad = copy.deepcopy(raw)
    bad["train"]["recipe"]["dp"]["warmup"] = 5
    with pytest.raises(
        ConfigError, match=r"p.yaml: train.recipe.dp: unknown key\(s\) \['warmup'\]"
    ):
        resolve(bad, source="p.yaml")
    bad = copy.deepcopy(raw)
    bad["train"]["recipe"]["vla"] = {"lr": 1e-4}
    with pytest.raises(ConfigError, match=r"train.recipe: unknown polic\(ies\) \['vla'\]"):
        resolve(bad)
    bad = copy.deepcopy(raw)
    bad["train"]["recipe"]["act"]["scheduler"] = "step"
    with pytest.raises(ConfigError, match=r"train.recipe.act.scheduler: expected one of"):
        resolve(bad)
    bad = copy.deepcopy(raw)
    bad["train"]["recipe"]["act"]["betas"] = [0.9, 1.5]
    with pytest.raises(ConfigError, match=r"train.recipe.act: betas must be in \[0, 1\)"):
        resolve(bad)
    bad = copy.deepcopy(raw)
    bad["train"]["lr"] = 1e-4  # moved into the recipes
    with pytest.raises(ConfigError, match=r"train: unknown key\(s\) \['lr'\]"):
        resolve(bad)


@pytest.mark.parametrize(("bf16", "expected"), [(True, "bf16-mixed"), (False, "32-true")])
def test_auto_precision_follows_the_cpu(monkeypatch, bf16: bool, expected: str) -> None:
    """precision auto: bf16-mixed only where the CPU has bf16 hardware (emulated bf16 is slower
    than fp32); an explicit precision is kept as written."""
    import corract.config as config

    monkeypatch.setattr(config, "cpu_has_bf16", lambda: bf16)
    assert compose_params(None, ["train.precision=auto"]).train.resolved_precision() == expected
    explicit = compose_params(None, ["train.precision=bf16-mixed"]).train
    assert explicit.resolved_precision() == "bf16-mixed"


def test_yaml_scalars_are_exact_and_lists_fill_tuples(raw: dict) -> None:
    """No string-to-number or number-to-bool coercion; an int is a float; a list is a tuple."""
    bad = copy.deepcopy(raw)
    bad["train"]["epochs"] = "5"
    with pytest.raises(ConfigError, match=r"^p.yaml: train.epochs: expected an integer, got '5'$"):
        resolve(bad, source="p.yaml")
    bad = copy.deepcopy(raw)
    bad["data"]["std_min"] = True
    with pytest.raises(ConfigError, match=r"data.std_min: expected a number, got True"):
        resolve(bad)
    bad = copy.deepcopy(raw)
    bad["data"]["keep_failed"] = 1
    with pytest.raises(ConfigError, match=r"data.keep_failed: expected true or false, got 1"):
        resolve(bad)
    good = copy.deepcopy(raw)
    good["data"]["std_min"] = 1
    good["sim"]["target_speed_range"] = [0.005, 0.01]
    good["spacecraft"]["joints"] = ["joint1"]
    p = resolve(good)
    assert type(p.data.std_min) is float and p.data.std_min == 1.0
    assert p.sim.target_speed_range == (0.005, 0.01)
    assert p.spacecraft.joints == ("joint1",)


@dataclasses.dataclass(frozen=True)
class _Inner:
    n: int
    pair: tuple[float, float] = (0.0, 1.0)


@dataclasses.dataclass(frozen=True)
class _Outer:
    inner: _Inner
    rates: dict[str, float] = dataclasses.field(default_factory=dict)
    names: tuple[str, ...] | None = None


def test_build_names_each_kind_of_problem() -> None:
    """The builder's messages: missing keys, tuple lengths, mapping keys, a section that is not a
    mapping, and the count of the problems after the first (unknown keys come first)."""
    assert build(_Outer, {"inner": {"n": 1, "pair": [2, 3]}}, "o") == _Outer(_Inner(1, (2.0, 3.0)))
    with pytest.raises(ConfigError, match=r"^o.inner: missing required key\(s\) \['n'\]$"):
        build(_Outer, {"inner": {}}, "o")
    with pytest.raises(ConfigError, match=r"^_Outer: missing required key\(s\) \['inner'\]$"):
        build(_Outer, None)
    with pytest.raises(ConfigError, match=r"^o.inner.pair: expected 2 items, got 1$"):
        build(_Outer, {"inner": {"n": 1, "pair": [1]}}, "o")
    with pytest.raises(ConfigError, match=r"^o.rates: expected a string, got 1$"):
        build(_Outer, {"inner": {"n": 1}, "rates": {1: 0.5}}, "o")
    with pytest.raises(ConfigError, match=r"^o.names\[1\]: expected a string, got 2$"):
        build(_Outer, {"inner": {"n": 1}, "names": ["a", 2]}, "o")
    with pytest.raises(ConfigError, match=r"^o.names: expected a list or null, got 'ab'$"):
        build(_Outer, {"inner": {"n": 1}, "names": "ab"}, "o")
    with pytest.raises(ConfigError, match=r"^o: expected a mapping for _Outer, got 5$"):
        build(_Outer, 5, "o")  # type: ignore[arg-type]
    with pytest.raises(
        ConfigError,
        match=r"^o.inner: unknown key\(s\) \['m'\]; known keys: n, pair "
        r"\(and 1 more: o.inner.pair\)$",
    ):
        build(_Outer, {"inner": {"n": 1, "pair": "ab", "m": 0}}, "o")


@pytest.mark.parametrize(
    ("section", "key", "value", "names"),
    [
        ("train", "eval_seed_offset", 100_002, "validation .* and of test"),
        ("train", "eval_seed_offset", 10, "demonstrations .* and of validation"),
        ("eval", "seed_offset", 30, "demonstrations .* and of test"),
    ],
)
def test_overlapping_seed_ranges_are_an_error(raw: dict, section, key, value, names) -> None:
    raw = copy.deepcopy(raw)
    raw["train"]["eval_every_epochs"] = 1
    raw[section][key] = value
    with pytest.raises(ConfigError, match=f"p.yaml: the seeds of {names}.*overlap"):
        resolve(raw, "p.yaml")
    resolve(copy.deepcopy(raw) | {section: {**raw[section], key: 200_000}}, "p.yaml")
