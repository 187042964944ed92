"""Sweeps: a grid file -> validated points, each a DVC experiment's `-S` overrides; summaries.

Pure logic, no Prefect and no `dvc exp run` (pipeline/flows.py runs the points). A grid file
(`sweeps/<name>.yaml`):

    name: gap                   # [A-Za-z0-9_-]+: the sweep id's prefix, the experiments' names
    description: corract with pair gaps 1, 3 and 5
    profile: cpu                # -S profile=cpu (default: the profile of ./params.yaml)
    policies: [corract]         # optional: -S eval.policies=[corract], and `dvc exp run evaluate`
    targets: []                 # optional: the stages to run (default: all, or evaluate, above)
    fixed: {train.epochs: 5}    # overrides of every point
    grid: {data.pair_gap: [1, 3, 5]}   # the cartesian product, the last key varying fastest
    runner: {kind: threads, workers: 1, address: null}   # corract.runner.RunnerSpec

Every key of `fixed` and `grid` is a dotted key of params.yaml as DVC would compose it for the
profile (`dvc_params`): it must exist there, and every value must have that value's type (an
integer for an integer, a number for a float, true/false for a boolean, a string for a string, a
list for a list; any value where params hold null). Each point is then composed exactly as
`dvc exp run -S ...` would (DVC's own functions, Hydra when `hydra.enabled` is set in
.dvc/config) and built with `corract.config.resolve`, so a value out of range (`data.pair_gap: 0`)
is an error too. Every error is a `ConfigError` naming the file and the key, before anything runs.

Identity: a point's key hashes its profile, targets and overrides; its experiment is named
`<name>-<key>` (DVC names experiments per baseline commit), so a rerun, or another grid of the same
name sharing the point, finds it. The sweep id is `<name>-<hash of all points>`.

Summaries across seeds (`sweep_summary`, `runs_frame`) are corract/sweep_summary.py.
"""

from __future__ import annotations

import configparser
import copy
import dataclasses
import hashlib
import itertools
import json
import math
import os
import re
import shutil
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

from corract.runner import RunnerSpec
from corract.schema import ConfigError

SWEEP_DIR = "sweeps"  # the built-in grids
# MLflow tag names (pipeline.tracking.sweep_tags writes them from the environment)
TAG_SWEEP = "corract.sweep_id"
TAG_POINT = "corract.sweep_point"
TAG_KEY_PREFIX = "corract.sweep."
SEED_KEYS = ("seed", "train.seed")  # what a seeds sweep varies; summaries aggregate over them
# overrides that choose what a point runs, not how it trains or evaluates: a metrics file's own
# `policy` and `scenario` already say which of them it belongs to
CHOOSERS = ("eval.policies", "eval.scenarios")
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]*")
_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")


# ---------------------------------------------------------------------------- the grid file
def _grid_model() -> type:
    """The grid file's pydantic model (built lazily: pydantic is only needed here)."""
    from pydantic import BaseModel, ConfigDict, Field

    class Runner(BaseModel):
        model_config = ConfigDict(extra="forbid")
        kind: str = "threads"
        workers: int = Field(1, ge=1)
        address: str | None = None

    class GridFile(BaseModel):
        model_config = ConfigDict(extra="forbid")
        name: str
        description: str = ""
        profile: str | None = None
        policies: list[str] | None = None
        targets: list[str] | None = None
        fixed: dict[str, Any] = Field(default_factory=dict)
        grid: dict[str, list[Any]]
        runner: Runner = Field(default_factory=Runner)

    return GridFile


@dataclasses.dataclass(frozen=True)
class Point:
    """One point of a sweep: the overrides of one DVC experiment."""

    index: int
    overrides: dict[str, Any]  # dotted key -> value (fixed first, then the grid's keys)
    key: str  # hash of profile, targets and overrides
    exp_name: str  # the DVC experiment's name: <sweep name>-<key>

    def set_args(self, profile: str) -> list[str]:
        """`-S` arguments of `dvc exp run`: the profile first, then every override."""
        args = ["-S", f"profile={profile}"]
        for k, v in self.overrides.items():
            args += ["-S", hydra_override(k, v)]
        return args

    def env_json(self, sweep_id: str) -> str:
        """CORRACT_SWEEP_POINT: what the stages' MLflow runs tag (pipeline.tracking.sweep_tags)."""
        return json.dumps(
            {"id": self.key, "sweep": sweep_id, "exp": self.exp_name, "overrides": self.overrides}
        )


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A validated grid: its points, in order."""

    name: str
    sweep_id: str
    description: str
    profile: str
    targets: tuple[str, ...]
    points: tuple[Point, ...]
    runner: RunnerSpec
    source: str  # the grid file
    swept: tuple[str, ...]  # the grid's keys (not the fixed ones)


def resolve_grid_path(grid: str | os.PathLike, project: str | os.PathLike = ".") -> Path:
    """GRID as given, or `sweeps/<GRID>.yaml` of the project for a bare name (`seeds`)."""
    path = Path(grid)
    if path.is_file():
        return path
    builtin = Path(project) / SWEEP_DIR / f"{grid}.yaml"
    if path.suffix == "" and builtin.is_file():
        return builtin
    known = sorted(p.stem for p in (Path(project) / SWEEP_DIR).glob("*.yaml"))
    raise FileNotFoundError(f"{grid}: grid file not found (built-in grids: {', '.join(known)})")


def _read_grid_file(path: Path) -> Any:
    from pydantic import ValidationError

    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {err}") from None
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: expected a mapping (name, profile, grid, ...), got {raw!r}")
    try:
        return _grid_model().model_validate(raw)
    except ValidationError as err:
        first = err.errors()[0]
        where = ".".join(str(x) for x in first["loc"]) or "(top level)"
        more = f" (and {err.error_count() - 1} more)" if err.error_count() > 1 else ""
        raise ConfigError(f"{path}: {where}: {first['msg']}{more}") from None


# ------------------------------------------------------------------- params as DVC makes them
def hydra_config(project: str | os.PathLike = ".") -> dict[str, str] | None:
    """DVC's `[hydra]` settings (.dvc/config, then .dvc/config.local) when hydra is enabled:
    then `dvc exp run -S` composes params.yaml from conf/; None otherwise."""
    found: dict[str, str] = {}
    for name in ("config", "config.local"):
        parser = configparser.ConfigParser()
        try:
            parser.read(Path(project) / ".dvc" / name)
        except configparser.Error:
            continue
        if parser.has_section("hydra"):
            found.update({k: v.strip() for k, v in parser.items("hydra")})
    if found.get("enabled", "false").lower() not in ("true", "1", "yes"):
        return None
    return {
        "config_dir": found.get("config_dir", "conf"),
        "config_name": found.get("config_name", "config"),
        "plugins_path": found.get("plugins_path", ""),
    }


def dvc_params(project: str | os.PathLike, set_args: Iterable[str]) -> dict[str, Any]:
    """The params.yaml `dvc exp run -S A -S B ...` would write: DVC's own functions, on a copy.

    With Hydra enabled: conf/ composed with the overrides (`compose_and_dump`, as DVC does); else
    the project's params.yaml with the overrides applied (`apply_overrides`).
    """
    from dvc.utils.hydra import apply_overrides, compose_and_dump

    project = Path(project).resolve()
    overrides = list(set_args)
    with tempfile.TemporaryDirectory(prefix="corract-sweep-") as tmp:
        out = Path(tmp) / "params.yaml"
        try:
            hydra = hydra_config(project)
            if hydra is not None:
                conf, name = project / hydra["config_dir"], hydra["config_name"]
                if not (conf / f"{name}.yaml").is_file():
                    raise ConfigError(f"{conf / name}.yaml: not found (hydra is enabled)")
                plugins = str(project / hydra["plugins_path"])
                compose_and_dump(out, str(conf), None, name, plugins, overrides)
            else:
                src = project / "params.yaml"
                if not src.is_file():
                    raise ConfigError(f"{src}: params file not found")
                shutil.copyfile(src, out)
                apply_overrides(out, overrides)
        except ConfigError:
            raise
        except Exception as err:  # Hydra's and DVC's own errors: an override it cannot apply
            msg = str(err).split("\nConfig search path")[0].strip()
            raise ConfigError(f"{' '.join(overrides)}: {type(err).__name__}: {msg}") from None
        return yaml.safe_load(out.read_text()) or {}


def available_profiles(project: str | os.PathLike = ".") -> list[str] | None:
    """The profiles `-S profile=P` can pick: conf/profile/*.yaml with Hydra, else the keys of
    params.yaml's `profiles:`; None if the project has neither (any value goes)."""
    hydra = hydra_config(project)
    if hydra is not None:
        return sorted(
            p.stem for p in (Path(project) / hydra["config_dir"] / "profile").glob("*.yaml")
        )
    path = Path(project) / "params.yaml"
    raw = yaml.safe_load(path.read_text()) if path.is_file() else None
    profiles = raw.get("profiles") if isinstance(raw, dict) else None
    return sorted(profiles) if isinstance(profiles, dict) else None


def current_profile(project: str | os.PathLike = ".") -> str:
    """The `profile:` of the project's params.yaml (cpu if it has none)."""
    path = Path(project) / "params.yaml"
    raw = yaml.safe_load(path.read_text()) if path.is_file() else {}
    return str((raw or {}).get("profile") or "cpu")


def _lookup(mapping: Mapping[str, Any], key: str) -> tuple[bool, Any]:
    node: Any = mapping
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return False, None
        node = node[part]
    return True, node


def _siblings(mapping: Mapping[str, Any], key: str) -> list[str]:
    parent = key.rpartition(".")[0]
    found, node = _lookup(mapping, parent) if parent else (True, mapping)
    return sorted(node) if found and isinstance(node, Mapping) else []


def _type_error(expected: Any, value: Any) -> str | None:
    """Why `value` cannot replace `expected` (None: it can)."""
    if expected is None:
        return None
    if isinstance(value, dict):
        return "a mapping (override its keys one by one: section.key)"
    if isinstance(expected, bool):
        return None if isinstance(value, bool) else "true or false"
    if isinstance(expected, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
        return None if ok else "an integer"
    if isinstance(expected, float):
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        return None if ok else "a number"
    if isinstance(expected, str):
        return None if isinstance(value, str) else "a string"
    if isinstance(expected, list):
        return None if isinstance(value, list) else "a list"
    if isinstance(expected, dict):
        return "a key inside this mapping (section.key), not the mapping itself"
    return None


def hydra_override(key: str, value: Any) -> str:
    """`key=value` in Hydra's override grammar (what `dvc exp run -S` parses)."""
    return f"{key}={_hydra_value(value)}"


def _hydra_value(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return "'" + value.replace("\\", "\\\\").replace("'", "\\'") + "'"
    if isinstance(value, list | tuple):
        return "[" + ",".join(_hydra_value(v) for v in value) + "]"
    raise ConfigError(f"cannot write {value!r} as a Hydra override")


def _digest(obj: Any, n: int) -> str:
    return hashlib.sha1(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:n]


# ------------------------------------------------------------------------------ validation
def load_grid(
    grid: str | os.PathLike,
    project: str | os.PathLike = ".",
    *,
    check_points: bool = True,
) -> Sweep:
    """Read and validate a grid file against the project's params (see the module docstring).

    `check_points`: also compose every point as DVC would and build it with
    `corract.config.resolve` (a value out of range is an error; about a second per point).
    """
    path = resolve_grid_path(grid, project)
    g = _read_grid_file(path)
    where = str(path)
    if not _NAME.fullmatch(g.name):
        raise ConfigError(f"{where}: name: expected letters, digits, - and _, got {g.name!r}")
    if not g.grid:
        raise ConfigError(f"{where}: grid: empty; give at least one key with a list of values")
    profile = g.profile or current_profile(project)
    profiles = available_profiles(project)
    if profiles is not None and profile not in profiles:
        raise ConfigError(f"{where}: profile: no profile {profile!r}; available: {profiles}")
    base = dvc_params(project, [f"profile={profile}"])  # also checks the profile exists

    both = sorted(set(g.fixed) & set(g.grid))
    if both:
        raise ConfigError(f"{where}: {both}: in both fixed and grid")
    for section, entries in (("fixed", {k: [v] for k, v in g.fixed.items()}), ("grid", g.grid)):
        for key, values in entries.items():
            at = f"{where}: {section}.{key}"
            if not _KEY.fullmatch(key):
                raise ConfigError(f"{at}: not a dotted key (section.key)")
            if key == "profile":
                raise ConfigError(f"{at}: the profile is the grid file's top-level `profile:`")
            if not values:
                raise ConfigError(f"{at}: empty list; give at least one value")
            found, current = _lookup(base, key)
            if not found:
                known = _siblings(base, key)
                hint = f"; known here: {', '.join(known)}" if known else ""
                raise ConfigError(f"{at}: no such key in the params of profile {profile}{hint}")
            for i, value in enumerate(values):
                why = _type_error(current, value)
                if why is not None:
                    item = "" if section == "fixed" else f"[{i}]"
                    raise ConfigError(
                        f"{at}{item}: expected {why} (params hold {current!r}), got {value!r}"
                    )
            dupes = [v for i, v in enumerate(values) if v in values[:i]]
            if dupes:
                raise ConfigError(f"{at}: repeated value(s) {dupes}")

    fixed = dict(g.fixed)
    targets = list(g.targets or [])
    if g.policies is not None:
        if not g.policies:
            raise ConfigError(f"{where}: policies: empty list; omit it for every policy")
        known = sorted((base.get("policy") or {}).keys())
        bad = [p for p in g.policies if known and p not in known]
        if bad:
            raise ConfigError(f"{where}: policies: unknown {bad}; known: {known}")
        if "eval.policies" in fixed or "eval.policies" in g.grid:
            raise ConfigError(f"{where}: give policies or eval.policies, not both")
        fixed = {"eval.policies": list(g.policies), **fixed}
        targets = targets or ["evaluate"]

    try:
        runner = RunnerSpec(g.runner.kind, g.runner.workers, g.runner.address)
    except ConfigError as err:
        raise ConfigError(f"{where}: {err}") from None
    keys = list(g.grid)
    points = []
    for index, combo in enumerate(itertools.product(*(g.grid[k] for k in keys))):
        overrides = {**fixed, **dict(zip(keys, combo, strict=True))}
        key = _digest({"profile": profile, "targets": targets, "overrides": overrides}, 8)
        points.append(Point(index, overrides, key, f"{g.name}-{key}"))
    sweep = Sweep(
        name=g.name,
        sweep_id=f"{g.name}-{_digest([p.key for p in points], 6)}",
        description=g.description,
        profile=profile,
        targets=tuple(targets),
        points=tuple(points),
        runner=runner,
        source=where,
        swept=tuple(keys),
    )
    if check_points:
        for point in sweep.points:
            check_point(project, sweep, point)
    return sweep


def check_point(project: str | os.PathLike, sweep: Sweep, point: Point) -> None:
    """Compose the point as `dvc exp run` would and build corract's `Params` from it."""
    from corract.config import resolve

    args = point.set_args(sweep.profile)[1::2]
    label = f"{sweep.source}: point {point.index} ({', '.join(args[1:]) or 'no overrides'})"
    try:
        mapping = dvc_params(project, args)
        resolve(copy.deepcopy(mapping), source="params")
    except ConfigError as err:
        raise ConfigError(f"{label}: {err}") from None


def point_metrics(metrics: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """The metrics files (file -> data, as `dvc exp show` gives them) that a point's stages wrote.

    An experiment's commit holds every metrics file of the baseline, also those of policies and
    scenarios the point did not run: a point with `eval.policies: [act]` still carries
    `models/dp.json` and `results/eval/dp-*/metrics.json` of the baseline's training. A file
    whose `policy` (`scenario`) entry lies outside the point's `eval.policies` (`eval.scenarios`)
    override is such a file and is left out; a file naming neither (results/limits.json) stays.
    """
    keep = {}
    for file, data in metrics.items():
        if isinstance(data, Mapping):
            stale = [
                data[field] not in overrides[key]
                for field, key in (("policy", "eval.policies"), ("scenario", "eval.scenarios"))
                if field in data and isinstance(overrides.get(key), list)
            ]
            if any(stale):
                continue
        keep[file] = data
    return keep
