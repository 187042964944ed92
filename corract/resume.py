"""Resuming a killed training run: where Lightning's checkpoint lives, and whether it fits.

A run resumes from `last.ckpt` only when the checkpoint's resume key (the policy, its config and
recipe, seed, batch size, precision, split and data) and its parameter shapes equal this run's
(see `corract.train.fit`); otherwise training starts fresh and says why.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import torch
from torch import nn

from corract.config import Params, RecipeConfig


def checkpoint_dir(out: Path) -> Path:
    """Lightning's checkpoints of the run writing policy file `out`: `models/act.ckpt` ->
    `models/act.lightning/` (last.ckpt there)."""
    return out.with_name(f"{out.stem}.lightning")


def resume_key(
    params: Params, policy_name: str, recipe: RecipeConfig, features: dict, stats: dict, pairs: Path
) -> dict[str, Any]:
    """What a checkpoint must have been made with for a run to resume from it: the policy, its
    config and recipe, seed, batch size, precision, the split and the data (features, stats, the
    store's fingerprint). Not the planned length (epochs, max_steps): a run may be extended.

    Plain JSON values (tuples as lists), as they come back from a checkpoint.
    """
    from corract.data.pairs import open_pairs

    attrs = dict(open_pairs(pairs).attrs)
    key = {
        "policy": policy_name,
        "policy_config": dataclasses.asdict(params.policy_config(policy_name)),
        "recipe": dataclasses.asdict(recipe),
        "seed": params.train_seed,
        "data_seed": params.seed,
        "batch_size": params.train.batch_size,
        "precision": params.train.resolved_precision(),
        "val_fraction": params.data.val_fraction,
        "features": dict(features),
        "stats": {k: [float(x) for x in v] for k, v in sorted(stats.items())},
        "data": {k: attrs.get(k) for k in ("store_fingerprint", "n_frames", "n_episodes")},
    }
    return json.loads(json.dumps(key))


def _differences(a: Any, b: Any, prefix: str = "") -> list[str]:
    """Dotted keys where two nested mappings differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        out: list[str] = []
        for k in sorted(set(a) | set(b), key=str):
            out += _differences(a.get(k), b.get(k), f"{prefix}.{k}" if prefix else str(k))
        return out
    return [] if a == b else [prefix or "(all)"]


# The key under which a Lightning checkpoint of `fit` keeps the MLflow run it was logged to, so
# the run that resumes it logs on to the same run (one run, every step) rather than a new one.
RUN_ID_KEY = "mlflow_run_id"


@dataclasses.dataclass(frozen=True)
class ResumePoint:
    """What `resume_check` found: `step` is None when the checkpoint cannot be resumed (`why`
    says why); `run_id` is the tracking run the checkpoint was logged to, if any."""

    step: int | None
    why: str = ""
    run_id: str | None = None


def resume_check(
    last: Path,
    key: dict[str, Any],
    module: nn.Module,
    epochs: int | None = None,
    max_steps: int = -1,
) -> ResumePoint:
    """Whether `last` can be resumed by this run: its global step (and tracking run), else why not.

    A checkpoint past this run's plan (more than `epochs` epochs or `max_steps` steps in) is not
    resumed: Lightning would stop at once and the shorter plan would export the longer run's
    weights. Loaded with weights_only=True (Lightning checkpoints of `fit` hold tensors and plain
    values only); a file cut short by a kill while it was written is reported, not raised.
    """
    try:
        ckpt = torch.load(last, map_location="cpu", weights_only=True)
    except Exception as err:
        return ResumePoint(None, f"unreadable ({type(err).__name__}: {str(err)[:200]})")
    saved = (ckpt.get("hyper_parameters") or {}).get("resume_key")
    if saved != key:
        diff = _differences(saved, key) if isinstance(saved, dict) else ["(no resume key)"]
        more = f" and {len(diff) - 5} more" if len(diff) > 5 else ""
        why = f"made with another configuration ({', '.join(diff[:5])}{more} differ)"
        return ResumePoint(None, why)
    shapes = lambda sd: {k: tuple(v.shape) for k, v in sd.items()}
    if shapes(ckpt.get("state_dict") or {}) != shapes(module.state_dict()):
        return ResumePoint(None, "its parameters do not fit this model (the model's code changed)")
    step, epoch = int(ckpt.get("global_step", 0)), int(ckpt.get("epoch", 0))
    if epochs is not None and epoch > epochs:
        return ResumePoint(None, f"it is {epoch} epochs in, past this run's {epochs}")
    if max_steps > 0 and step > max_steps:
        return ResumePoint(None, f"it is {step} steps in, past this run's max_steps {max_steps}")
    run_id = ckpt.get(RUN_ID_KEY)
    return ResumePoint(step, "", run_id if isinstance(run_id, str) and run_id else None)
