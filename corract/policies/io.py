"""Policy files: tensors and primitives only, so they load with `torch.load(weights_only=True)`."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import torch

from corract.config import InferenceConfig
from corract.data.atomic import atomic_file
from corract.policies.base import Policy, PolicyFeatures, make_policy
from corract.schema import ConfigError, build
from corract.torchio import load_weights_only

FORMAT_VERSION = 1


def _plain(value: Any) -> Any:
    # tuples -> lists so the file round-trips through the schema builder
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def policy_payload(policy: Policy, extra: dict | None = None) -> dict[str, Any]:
    """The dict written by `save_policy` (also usable inside a Lightning checkpoint)."""
    return {
        "format_version": FORMAT_VERSION,
        "policy": policy.name,
        "config": _plain(dataclasses.asdict(policy.config)),
        "features": _plain(dataclasses.asdict(policy.features)),
        "stats": policy.stats(),
        "inference": _plain(dataclasses.asdict(policy.inference)),
        "state_dict": {k: v.detach().cpu() for k, v in policy.state_dict().items()},
        "extra": extra or {},
    }


def save_policy(policy: Policy, path: str | os.PathLike, extra: dict | None = None) -> Path:
    """Write `policy` to `path` atomically (temporary file in the same folder, then rename)."""
    path = Path(path)
    with atomic_file(path) as tmp:
        torch.save(policy_payload(policy, extra), tmp)
    return path


def policy_from_payload(payload: Any, where: str, map_location: Any = "cpu") -> Policy:
    """Rebuild a policy from a `policy_payload` dict; errors name `where`."""
    from corract.policies.registry import policy_config_cls

    need = ("policy", "config", "features", "stats", "inference", "state_dict")
    if not isinstance(payload, dict) or any(k not in payload for k in need):
        got = sorted(payload) if isinstance(payload, dict) else type(payload).__name__
        raise ValueError(f"{where}: not a corract policy file (expected keys {need}, got {got})")
    name = payload["policy"]
    try:
        config = build(policy_config_cls(name), payload["config"], f"{where}: config")
        inference = build(InferenceConfig, payload["inference"], f"{where}: inference")
        features = PolicyFeatures.from_any(payload["features"])
    except (KeyError, ConfigError, ValueError, TypeError) as err:
        raise ValueError(f"{where}: {err}") from None
    policy = make_policy(name, config, features, payload["stats"], inference, pretrained=False)
    try:
        policy.load_state_dict(payload["state_dict"], strict=True)
    except RuntimeError as err:
        raise ValueError(f"{where}: state_dict does not fit policy {name!r}: {err}") from None
    return policy.to(map_location) if map_location is not None else policy


def load_policy(path: str | os.PathLike, map_location: Any = "cpu") -> Policy:
    """Load a file written by `save_policy` (weights_only, so no code runs from the file)."""
    payload = load_weights_only(path, "policy file")
    policy = policy_from_payload(payload, str(path), map_location)
    policy.eval()
    return policy


def training_run_id(path: str | os.PathLike) -> str | None:
    """The MLflow run id `corract train run` stored in a policy file (None: trained untracked)."""
    payload = load_weights_only(path, "policy file")
    extra = (payload.get("extra") if isinstance(payload, dict) else None) or {}
    run_id = extra.get("mlflow_run_id")
    return str(run_id) if run_id else None
