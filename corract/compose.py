"""conf/ -> params.yaml: Hydra composition, exactly as DVC composes (corract/config.py reads the
result).

One composition rule, DVC's: `conf/config.yaml` holds the defaults and a defaults list that picks
a profile, `conf/profile/<name>.yaml` holds that profile's overrides, and Hydra composes them
(`hydra.compose` under `initialize_config_dir`, then `OmegaConf.resolve`), a `key=value` override
applying last. `dvc exp run -S ...` does exactly this (hydra is enabled in .dvc/config) and writes
the result to params.yaml; `corract params use PROFILE` does the same here (`write_params`).

- `compose_params(profile, overrides)` composes conf/ (default: ./conf) in memory, for tests and
  `--profile` options;
- `params_from_cli(params_file, profile)` is the commands' rule: a profile composed, or a
  resolved params file read (`corract.config.load_params`).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

from corract.config import (
    DEFAULT_CONF,
    DEFAULT_PARAMS,
    Params,
    _no_env_profile,
    load_params,
    resolve,
)
from corract.schema import ConfigError

CONFIG_NAME = "config"  # conf/config.yaml (DVC's default hydra.config_name)
PROFILE_GROUP = "profile"  # conf/profile/<name>.yaml


def available_profiles(conf_dir: str | os.PathLike | None = None) -> list[str]:
    """The profiles conf/ offers: the names of conf/profile/*.yaml."""
    folder = Path(conf_dir if conf_dir is not None else DEFAULT_CONF) / PROFILE_GROUP
    return sorted(p.stem for p in folder.glob("*.yaml"))


def _overrides(profile: str | None, overrides: tuple[str, ...] | list[str]) -> list[str]:
    out = [] if profile is None else [f"{PROFILE_GROUP}={profile}"]
    return [*out, *overrides]


def compose_config(
    profile: str | None = None,
    overrides: tuple[str, ...] | list[str] = (),
    conf_dir: str | os.PathLike | None = None,
) -> Any:
    """The OmegaConf config Hydra composes from conf/, resolved, exactly as DVC composes it.

    `profile` picks conf/profile/<profile>.yaml (None: the defaults list's choice); `overrides`
    are Hydra overrides (`train.epochs=5`, `profile=smoke`), applied after the profile.
    """
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    conf = Path(conf_dir if conf_dir is not None else DEFAULT_CONF)
    if not (conf / f"{CONFIG_NAME}.yaml").is_file():
        raise ConfigError(f"{conf / CONFIG_NAME}.yaml: config not found (the Hydra conf/ folder)")
    if profile is not None and profile not in available_profiles(conf):
        raise ConfigError(
            f"{conf / PROFILE_GROUP}: no profile {profile!r}; available: {available_profiles(conf)}"
        )
    args = _overrides(profile, overrides)
    try:
        with initialize_config_dir(str(conf.resolve()), version_base=None):
            cfg = compose(config_name=CONFIG_NAME, overrides=args)
        OmegaConf.resolve(cfg)
    except (HydraException, OmegaConfBaseException) as err:
        where = f" with {args}" if args else ""
        raise ConfigError(f"{conf}: composing {CONFIG_NAME}.yaml{where}: {err}") from None
    return cfg


def _compose(
    profile: str | None, overrides: tuple[str, ...] | list[str], conf_dir: str | os.PathLike | None
) -> tuple[Any, Params]:
    from omegaconf import OmegaConf

    cfg = compose_config(profile, overrides, conf_dir)
    conf = Path(conf_dir if conf_dir is not None else DEFAULT_CONF)
    args = _overrides(profile, overrides)
    source = f"{conf / CONFIG_NAME}.yaml" + (f" [{' '.join(args)}]" if args else "")
    return cfg, resolve(OmegaConf.to_container(cfg), source=source)


def compose_params(
    profile: str | None = None,
    overrides: tuple[str, ...] | list[str] = (),
    conf_dir: str | os.PathLike | None = None,
) -> Params:
    """`Params` composed from conf/ with `profile` and `overrides` (see `compose_config`)."""
    return _compose(profile, overrides, conf_dir)[1]


PARAMS_HEADER = """\
# GENERATED: the composition of conf/ ({what}), fully resolved. Do not edit by hand: edit
# conf/config.yaml or conf/profile/*.yaml, then recompose with `corract params use PROFILE
# [--set key=value ...]`, or let DVC compose it: `dvc exp run -S profile=P -S key=value` (hydra
# is enabled in .dvc/config; a `dvc exp run` rewrites this file without this header).
"""


def params_yaml_text(
    profile: str | None = None,
    overrides: tuple[str, ...] | list[str] = (),
    conf_dir: str | os.PathLike | None = None,
) -> tuple[str, Params]:
    """The composed params.yaml (a header, then exactly what DVC writes) and its `Params`."""
    from omegaconf import OmegaConf

    cfg, params = _compose(profile, overrides, conf_dir)
    what = " ".join([f"profile {params.profile}", *overrides])
    return PARAMS_HEADER.format(what=what) + OmegaConf.to_yaml(cfg), params


def write_params(
    out: str | os.PathLike = DEFAULT_PARAMS,
    profile: str | None = None,
    overrides: tuple[str, ...] | list[str] = (),
    conf_dir: str | os.PathLike | None = None,
) -> Params:
    """Compose conf/ and write the result to `out` atomically (validated first: a bad override
    leaves `out` untouched). Returns the `Params` written."""
    from corract.data.atomic import atomic_file

    text, params = params_yaml_text(profile, overrides, conf_dir)
    with atomic_file(out) as tmp:
        tmp.write_text(text)
    return dataclasses.replace(params, source=str(out))


def params_from_cli(
    params_file: str | os.PathLike | None = None, profile: str | None = None
) -> Params:
    """The commands' rule: `--profile P` composes ./conf with profile P (params.yaml unread);
    otherwise `--params PATH` (default ./params.yaml) is read as it is."""
    if profile is not None and params_file is not None:
        raise ConfigError("give --params PATH or --profile NAME, not both")
    if profile is not None:
        _no_env_profile()
        return compose_params(profile)
    return load_params(params_file)
