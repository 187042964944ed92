"""params.yaml -> typed config: profiles, validation errors that name the key."""

from __future__ import annotations

import copy

import pytest
import yaml

from corract.config import DEFAULT_PARAMS, PROFILES, load_params, resolve
from corract.schema import ConfigError


@pytest.fixture(scope="module")
def raw() -> dict:
    return yaml.safe_load(DEFAULT_PARAMS.read_text())


@pytest.mark.parametrize("profile", PROFILES)
def test_every_profile_resolves(profile: str) -> None:
    p = load_params(profile=profile)
    assert p.profile == profile
    assert p.sim.physics_hz % p.sim.control_hz == 0
    assert set(p.policy) >= {"act", "corract", "dp"}


def test_profiles_change_sizes() -> None:
    smoke, paper = load_params(profile="smoke"), load_params(profile="paper")
    assert (paper.sim.image_height, paper.sim.image_width) == (480, 640)
    assert smoke.sim.image_height < paper.sim.image_height
    assert smoke.data.episodes < paper.data.episodes


def test_env_var_picks_profile(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CORRACT_PROFILE", "smoke")
    assert load_params().profile == "smoke"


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


def test_bad_profile_and_literal(raw: dict) -> None:
    with pytest.raises(ConfigError, match="profile: expected one of"):
        resolve(raw, profile="huge")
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


def test_cli_reports_config_error_and_exits_nonzero(tmp_path, monkeypatch) -> None:
    import subprocess
    import sys

    monkeypatch.setenv("CORRACT_PROFILE", "enormous")
    out = subprocess.run(
        [sys.executable, "-m", "pipeline.cli", "params"], capture_output=True, text=True
    )
    assert out.returncode == 2
    assert "profile: expected one of" in out.stderr
    assert "Traceback" not in out.stderr


def test_dvc_stage_params_exist_in_params_yaml(raw: dict) -> None:
    """DVC fails a stage whose params key is missing; every profile must list what stages read."""
    dvc = yaml.safe_load((DEFAULT_PARAMS.parent / "dvc.yaml").read_text())
    for name, stage in dvc["stages"].items():
        for key in stage.get("params", []):
            node = raw
            for part in key.split("."):
                if "${" in part:  # a matrix item: checked through the policy registry
                    break
                assert isinstance(node, dict) and part in node, f"dvc.yaml {name}: params {key}"
                node = node[part]


def test_recipes_default_to_the_registered_reference_recipes(raw: dict) -> None:
    """params.yaml's top-level recipes are the methods' reference recipes registered with each
    policy (one fact, written in both places for the reader: they must agree), and a params file
    naming none gets them."""
    from corract.policies.registry import policy_recipe, registered_policies

    top = resolve({k: v for k, v in raw.items() if k != "profiles"}, profile="smoke")
    bare = copy.deepcopy(raw)
    del bare["train"]["recipe"]
    bare["profiles"]["smoke"]["train"].pop("recipe", None)
    plain = resolve(bare, profile="smoke")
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
