"""dvc.yaml cannot go stale: every project module a stage's command imports is one of its deps.

For each stage the test finds the code its `cmd` runs (the Typer command a `corract ...` call
dispatches to, or the script a `python bench/...` call runs) and follows imports statically, at
any depth (function-local imports included, so lazy imports count), then imports every module it
found in a fresh interpreter and adds what that pulled in at import time (registries, packages'
`__init__`). Each project file reached must lie under a declared dep (a file or a folder).

Two cuts, both about code that cannot change a stage's outputs:
- the CLI shell: `pipeline/cli.py` and the OTHER command groups' modules it registers (their
  module-level code only defines commands); in the stage's own command module, the other
  commands' bodies are skipped;
- for stages that build no policy (record, ingest, pairs, limits): `corract.config` validating
  `policy:` and `train.recipe` through the policy registry (`corract.policies.registry`, which
  imports every policy).
"""

from __future__ import annotations

import ast
import json
import shlex
import subprocess
import sys
from functools import cache
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("corract", "sim", "pipeline")
NO_POLICY_STAGES = {"record", "ingest", "pairs", "limits"}
# importing corract.policies.registry runs corract/policies/__init__.py, which imports every policy
REGISTRY_CUTS = {
    ("corract.config", "corract.policies"),
    ("corract.config", "corract.policies.registry"),
}


def module_file(name: str) -> Path | None:
    """The project file of module `name` (None: not a project module)."""
    if name.split(".")[0] not in PACKAGES:
        return None
    base = ROOT.joinpath(*name.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def _package(name: str, path: Path) -> str:
    return name if path.name == "__init__.py" else name.rpartition(".")[0]


@cache
def lazy_exports(package: str) -> dict[str, str]:
    """A package's lazily imported attributes (`_LAZY = {attr: (module, attr)}` in its
    `__init__`, resolved by `__getattr__`, as `sim` does): attr -> module."""
    path = module_file(package)
    if path is None or path.name != "__init__.py":
        return {}
    for node in _tree(path).body:
        if isinstance(node, ast.Assign) and [getattr(t, "id", None) for t in node.targets] == [
            "_LAZY"
        ]:
            table = ast.literal_eval(node.value)
            return {attr: module for attr, (module, _) in table.items()}
    return {}


def _imports(nodes: list[ast.AST], name: str, path: Path) -> set[str]:
    """Project modules imported anywhere inside `nodes` (of module `name` at `path`)."""
    found: set[str] = set()
    for node in nodes:
        for sub in ast.walk(node):
            if isinstance(sub, ast.Import):
                found.update(a.name for a in sub.names)
            elif isinstance(sub, ast.ImportFrom):
                base = sub.module or ""
                if sub.level:
                    pkg = _package(name, path).split(".")
                    pkg = pkg[: len(pkg) - sub.level + 1]
                    base = ".".join([*pkg, base] if base else pkg)
                found.add(base)
                lazy = lazy_exports(base)
                for a in sub.names:
                    found.add(lazy.get(a.name, f"{base}.{a.name}"))  # a submodule, or lazy
            elif isinstance(sub, ast.Attribute) and isinstance(sub.value, ast.Name):
                target = lazy_exports(sub.value.id).get(sub.attr)  # `import sim; sim.make_env`
                if target is not None:
                    found.add(target)
    out = set()
    for mod in found:
        parts = mod.split(".")
        out.update(".".join(parts[:i]) for i in range(1, len(parts) + 1))  # parent packages
    return {m for m in out if module_file(m) is not None}


@cache
def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(), str(path))


def closure(entries: dict[str, tuple[Path, list[ast.AST]]], cuts: set[tuple[str, str]]) -> set[str]:
    """Project modules reached from `entries` (module -> its file and the nodes that run)."""
    seen: set[str] = set(entries)
    todo = []
    for name, (path, nodes) in entries.items():
        todo += sorted(_imports(nodes, name, path))
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        path = module_file(name)
        todo += [m for m in _imports([_tree(path)], name, path) if (name, m) not in cuts]
    return {n for n in seen if module_file(n) is not None}  # scripts are entries, not modules


def _command(args: list[str]):
    """The (click) command `corract ARGS` dispatches to."""
    import typer

    from pipeline.cli import app

    cmd = typer.main.get_command(app)
    for arg in args:
        if not hasattr(cmd, "commands") or arg.startswith("-"):
            break
        cmd = cmd.commands[arg]
    return cmd


def _all_commands() -> list:
    """The callback of every command of `corract`."""
    import typer

    from pipeline.cli import app

    out, todo = [], [typer.main.get_command(app)]
    while todo:
        cmd = todo.pop()
        if hasattr(cmd, "commands"):
            todo += list(cmd.commands.values())
        if cmd.callback is not None:
            out.append(cmd.callback)
    return out


def _function_node(module: str, qualname: str) -> ast.AST:
    for node in ast.walk(_tree(module_file(module))):
        if isinstance(node, ast.FunctionDef) and node.name == qualname.rpartition(".")[2]:
            return node
    raise LookupError(f"{module}.{qualname}")


def stage_entries(cmd: str) -> dict[str, tuple[Path, list[ast.AST]]]:
    """The code one stage `cmd` runs: module -> its file and the nodes of it that run (see the
    module docstring)."""
    entries: dict[str, tuple[Path, list[ast.AST]]] = {}
    for part in cmd.split("&&"):
        words = shlex.split(part)
        if words[0] == "python":  # a script: all of it
            script = ROOT / words[1]
            entries[f"__script__.{script.stem}"] = (script, [_tree(script)])
            continue
        assert words[0] == "corract", f"unexpected stage command {part!r}"
        callback = _command(words[1:]).callback
        module, qualname = callback.__module__, callback.__qualname__
        mine = _function_node(module, qualname)
        others = {
            _function_node(c.__module__, c.__qualname__)
            for c in _all_commands()
            if c.__module__ == module and c is not callback
        }
        tree = _tree(module_file(module))
        skipped = {id(n) for o in others for n in ast.walk(o)}
        # the command, and the module's top level and helpers, but not the other commands
        nodes = [mine] + [
            node
            for node in ast.walk(tree)
            if isinstance(node, ast.FunctionDef | ast.Import | ast.ImportFrom)
            and id(node) not in skipped
            and node is not mine
        ]
        entries.setdefault(module, (module_file(module), []))[1].extend(nodes)
    return entries


def reached_files(stage: str, cmd: str) -> set[Path]:
    entries = stage_entries(cmd)
    cuts = REGISTRY_CUTS if stage in NO_POLICY_STAGES else set()
    names = closure(entries, cuts)
    files = {path for path, _ in entries.values()} | {module_file(n) for n in names}
    # what importing them pulls in at import time (registries filled by a package's __init__)
    importable = sorted(names)
    code = (
        "import importlib, json, sys\n"
        f"for n in {importable!r}: importlib.import_module(n)\n"
        "print(json.dumps([getattr(m, '__file__', None) for m in list(sys.modules.values())]))"
    )
    res = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    for f in filter(None, json.loads(res.stdout.splitlines()[-1])):
        path = Path(f)
        if path.is_relative_to(ROOT) and path.relative_to(ROOT).parts[0] in PACKAGES:
            files.add(path)
    return files


def _stages() -> dict[str, tuple[str, list[str]]]:
    """name -> (cmd, deps) with one representative of every matrix stage."""
    dvc = yaml.safe_load((ROOT / "dvc.yaml").read_text())
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    out = {}
    for name, stage in dvc["stages"].items():
        item = {"policy": "corract", "scenario": "standard"}
        cmd = " ".join(stage["cmd"].split())
        for key, value in item.items():
            cmd = cmd.replace(f"${{item.{key}}}", value)
        cmd = cmd.replace("${profile}", params["profile"])
        out[name] = (cmd, [str(d) for d in stage.get("deps", [])])
    return out


@pytest.mark.slow
@pytest.mark.parametrize("stage", sorted(_stages()))
def test_stage_deps_cover_every_module_its_command_imports(stage: str) -> None:
    cmd, deps = _stages()[stage]
    declared = [ROOT / d for d in deps]
    missing = sorted(
        str(f.relative_to(ROOT))
        for f in reached_files(stage, cmd)
        if f != ROOT / "pipeline" / "cli.py"
        and not any(f == d or f.is_relative_to(d) for d in declared)
    )
    assert not missing, f"dvc.yaml {stage}: deps miss {missing}"


def test_uncached_outputs_that_stages_read_travel_with_git() -> None:
    """An output kept out of DVC's cache (`cache: false`) that another stage reads must be in git:
    `dvc exp run --temp` (every sweep point) and a fresh clone get git's files and the cache's,
    nothing else. An ignored one is missing there, and the stage that reads it fails after
    its upstream stages ran (stop 40: every evaluate of a sweep point, on the bench's latency
    file, after a 46-minute training)."""
    from dvc.repo import Repo

    with Repo(str(ROOT)) as repo:
        stages = list(repo.index.stages)
        read = {d.def_path for st in stages for d in st.deps}
        uncached = sorted(
            o.def_path for st in stages for o in st.outs if not o.use_cache and o.def_path in read
        )
    assert uncached, "no uncached output is read by a stage: the check has nothing to check"
    ignored = subprocess.run(
        ["git", "check-ignore", "--no-index", *uncached], cwd=ROOT, capture_output=True, text=True
    ).stdout.split()
    assert not ignored, f"uncached outputs read by stages but ignored by git: {ignored}"


def test_no_stage_output_turns_the_run_cache_off() -> None:
    """DVC's run cache never saves a stage with a `persist` output (dvc.stage.cache._can_hash), so
    such a train stage retrained in every sweep point whose experiment was gone, even where a
    point with the very same training had run (stop 41). tests/test_sweep_flow.py shows the
    restore on a toy project; this holds the real stages to it."""
    from dvc.repo import Repo

    with Repo(str(ROOT)) as repo:
        stages = list(repo.index.stages)
        persisted = sorted(f"{st.addressing}: {o.def_path}" for st in stages for o in st.outs
                           if o.persist)  # fmt: skip
        trains = [st for st in stages if st.addressing.startswith("train@")]
    assert trains, "no train stage: the check has nothing to check"
    assert not persisted, f"persisted outputs (no run cache for their stages): {persisted}"
