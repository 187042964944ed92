"""Explicit policy registry: name -> (config class, policy class).

Each policy folder registers itself with `@register_policy("name", ConfigClass, RECIPE)` on its
policy class, RECIPE being its method's reference optimisation recipe (`train.recipe.<name>` in
params.yaml overrides it). `corract.policies` imports every policy folder, so importing it fills
the registry.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class PolicyEntry:
    name: str
    config_cls: type
    policy_cls: type
    recipe: Any  # corract.config.RecipeConfig


POLICIES: dict[str, PolicyEntry] = {}


def register_policy(name: str, config_cls: type, recipe: Any) -> Callable[[type], type]:
    def wrap(policy_cls: type) -> type:
        if name in POLICIES:
            raise ValueError(f"policy {name!r} registered twice")
        POLICIES[name] = PolicyEntry(name, config_cls, policy_cls, recipe)
        return policy_cls

    return wrap


def get_policy_entry(name: str) -> PolicyEntry:
    import corract.policies  # noqa: F401  (fills the registry)

    if name not in POLICIES:
        raise KeyError(f"unknown policy {name!r}; registered: {sorted(POLICIES)}")
    return POLICIES[name]


def registered_policies() -> list[str]:
    import corract.policies  # noqa: F401

    return sorted(POLICIES)


def policy_config_cls(name: str) -> Any:
    return get_policy_entry(name).config_cls


def policy_recipe(name: str) -> Any:
    """The registered reference recipe (a `corract.config.RecipeConfig`) of policy `name`."""
    return get_policy_entry(name).recipe
