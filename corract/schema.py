"""Build typed, validated dataclasses from plain dicts (YAML), with pydantic.

One generic builder serves every config section: an unknown key or a value of the wrong type is a
`ConfigError` that names the dotted key, what was expected and the value given. Dataclasses may
validate their own ranges in `__post_init__` by raising `ValueError`; the error names its key path.

Pydantic (v2) validates the plain stdlib dataclasses themselves (running their `__post_init__`),
so the config classes stay free of pydantic. YAML's rules are "scalars exact, containers loose":
`"5"` is not an integer, `true` is not a number, an integer is a float (converted), a list fills a
tuple field and a mapping fills a dataclass. Neither of pydantic's global modes is that: strict
mode wants dataclass *instances* and real tuples; lax mode turns `"5"` into 5 and `1` into `true`.
Annotating every field with `pydantic.Strict()` would touch every config class (and a new field
could forget it), and `TypeAdapter(cls, config=...)` is refused for dataclasses. So the builder
takes the core schema pydantic generates for a class, once per class, and edits two things: the
scalar leaves (int, float, bool, str) become strict, exactly what `Strict()` does, and every
dataclass rejects unknown keys, exactly what `ConfigDict(extra="forbid")` does. The containers
keep lax mode. Pydantic's errors then become one `ConfigError` in this module's words.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
from typing import TYPE_CHECKING, Any, TypeVar, get_args, get_origin, get_type_hints

if TYPE_CHECKING:
    from pydantic_core import SchemaValidator

T = TypeVar("T")

_STRICT_LEAVES = ("int", "float", "bool", "str")
# pydantic error type -> what the message says was expected
_EXPECTED = {
    "int_type": "an integer",
    "int_parsing": "an integer",
    "int_from_float": "an integer",
    "float_type": "a number",
    "float_parsing": "a number",
    "bool_type": "true or false",
    "bool_parsing": "true or false",
    "string_type": "a string",
    "dict_type": "a mapping",
    "list_type": "a list",
    "tuple_type": "a list",
}


class ConfigError(ValueError):
    """A configuration value is missing, unknown or of the wrong type."""


def _yaml_rules(node: Any) -> None:
    """Under core schema `node` (in place): int/float/bool/str strict, dataclasses closed."""
    if isinstance(node, dict):
        if node.get("type") in _STRICT_LEAVES:
            node["strict"] = True
        elif node.get("type") == "dataclass-args":
            node["extra_behavior"] = "forbid"  # what ConfigDict(extra="forbid") sets
        for value in node.values():
            _yaml_rules(value)
    elif isinstance(node, list):
        for value in node:
            _yaml_rules(value)


@functools.cache
def _validator(cls: type) -> SchemaValidator:
    """The validator of dataclass `cls`, built once per class (schema generation takes ms)."""
    # imported here: pydantic costs ~0.1 s to import and commands that build no config skip it
    from pydantic import TypeAdapter
    from pydantic_core import SchemaValidator

    adapter = TypeAdapter(cls)
    adapter.rebuild(raise_errors=True)  # a name the annotations cannot resolve: say which, now
    schema = copy.deepcopy(adapter.core_schema)  # never edit pydantic's own copy
    _yaml_rules(schema)
    return SchemaValidator(schema)


def _hint_at(tp: Any, loc: tuple[Any, ...], strip: bool = True) -> Any:
    """The annotation found at `loc` (a pydantic error location) below type `tp` (`X` for
    `X | None` unless `strip` is false)."""
    for part in loc:
        tp = _strip_none(tp)
        args = get_args(tp)
        if dataclasses.is_dataclass(tp):
            tp = get_type_hints(tp).get(part, Any)
        elif get_origin(tp) is dict:
            tp = args[1] if args else Any
        elif get_origin(tp) is tuple and args and args[-1] is not Ellipsis:
            tp = args[part] if isinstance(part, int) and part < len(args) else Any
        elif get_origin(tp) in (list, tuple):
            tp = args[0] if args else Any
        else:
            return Any
    return _strip_none(tp) if strip else tp


def _strip_none(tp: Any) -> Any:
    """`X` for `X | None`, otherwise `tp`."""
    args = [a for a in get_args(tp) if a is not type(None)]
    return args[0] if len(args) == 1 and type(None) in get_args(tp) else tp


def _problems(cls: type, where: str, errors: list[dict[str, Any]]) -> list[tuple[str, str]]:
    """(dotted key, message) for each problem, unknown keys first and grouped per mapping."""

    def key(loc: tuple[Any, ...]) -> str:
        out = where
        for part in loc:
            out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
        return out or cls.__name__

    unknown: dict[tuple[Any, ...], list[str]] = {}
    missing: dict[tuple[Any, ...], list[str]] = {}
    other: list[tuple[str, str]] = []
    for err in errors:
        kind, loc, ctx = err["type"], tuple(err["loc"]), err.get("ctx") or {}
        got = f", got {err['input']!r}"
        if kind in ("unexpected_keyword_argument", "extra_forbidden"):
            unknown.setdefault(loc[:-1], []).append(str(loc[-1]))
        elif kind in ("missing", "missing_argument") and isinstance(loc[-1], int):
            need = len(get_args(_hint_at(cls, loc[:-1])))  # a fixed tuple given too few items
            other.append((key(loc[:-1]), f"expected {need} items, got {len(err['input'])}"))
        elif kind in ("missing", "missing_argument"):
            missing.setdefault(loc[:-1], []).append(str(loc[-1]))
        elif kind == "value_error":  # __post_init__ (or a validator) rejected the values
            other.append((key(loc), str(ctx.get("error", err["msg"]))))
        elif kind == "too_long":
            other.append((key(loc), f"expected {ctx['max_length']} items, got {len(err['input'])}"))
        elif kind == "literal_error":  # ctx: "'a', 'b' or 'c'"
            head, _, last = ctx["expected"].rpartition(" or ")
            other.append((key(loc), f"expected one of {head + ', ' if head else ''}{last}{got}"))
        elif kind in ("dataclass_type", "dataclass_exact_type"):
            other.append((key(loc), f"expected a mapping for {ctx['class_name']}{got}"))
        elif loc and loc[-1] == "[key]":  # a mapping's key: report it at the mapping
            want = _EXPECTED.get(kind, "another type")
            other.append((key(loc[:-2]), f"expected {want}, got {loc[-2]!r}"))
        elif kind in _EXPECTED:
            null = " or null" if type(None) in get_args(_hint_at(cls, loc, strip=False)) else ""
            other.append((key(loc), f"expected {_EXPECTED[kind]}{null}{got}"))
        else:
            other.append((key(loc), f"{err['msg']}{got}"))
    out = []
    for loc, names in unknown.items():
        parent = _hint_at(cls, loc)
        fields = dataclasses.fields(parent) if dataclasses.is_dataclass(parent) else ()
        known = ", ".join(sorted(f.name for f in fields if f.init))
        out.append((key(loc), f"unknown key(s) {sorted(names)}; known keys: {known}"))
    out += [(key(loc), f"missing required key(s) {names}") for loc, names in missing.items()]
    return out + other


def build(cls: type[T], data: dict[str, Any] | None, where: str = "") -> T:
    """Instantiate dataclass `cls` from `data`, rejecting unknown keys.

    Args:
        cls: the dataclass type.
        data: the mapping (missing keys take the dataclass defaults).
        where: the dotted key path used in error messages (for example ``"sim"``).

    Returns:
        The validated instance (tuple fields as tuples, float fields as floats).

    Raises:
        ConfigError: for the first problem (unknown keys first), naming the dotted key, what was
            expected and the value given; the message counts the other problems and names them.
    """
    from pydantic_core import ValidationError

    try:
        return _validator(cls).validate_python({} if data is None else data)
    except ValidationError as err:
        problems = _problems(cls, where, err.errors(include_url=False))
    (first_key, first), rest = problems[0], problems[1:]
    more = f" (and {len(rest)} more: {', '.join(k for k, _ in rest)})" if rest else ""
    raise ConfigError(f"{first_key}: {first}{more}") from None


def deep_merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """Return `base` updated recursively by `override` (mappings merge, other values replace)."""
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out
