"""Introspection: parameter counts and shapes MEASURED by running a policy on a dummy input.

Forward hooks record the backbone feature maps and the transformer encoder's input; corract's
correlation net records its own shape chain (`CorrelationNet.last_shapes`) during the pass.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from corract.config import Params
from corract.policies.base import Policy, PolicyFeatures, make_policy


def features_from_params(params: Params, state_dim: int | None = None) -> PolicyFeatures:
    """The features a DataModule would report for this profile on the simulator's own data: its
    cameras (`data.cameras` when set, else `sim.cameras`) and arm joints (from sim.config).

    For the bench's introspection and latency; training reads its features from the pair cache.
    """
    from sim.config import JOINT_NAMES

    dim = state_dim or len(JOINT_NAMES)
    cameras = params.data.cameras if params.data.cameras is not None else params.sim.cameras
    return PolicyFeatures(
        cameras=tuple(cameras),
        image_height=params.data.image_height,
        image_width=params.data.image_width,
        state_dim=dim,
        action_dim=dim,
        chunk_size=params.data.chunk_size,
        correlation_camera=params.data.correlation_camera,
        fps=float(params.sim.control_hz),
    )


def dummy_observation(
    f: PolicyFeatures, prev_cameras: tuple[str, ...], batch: int = 1, seed: int = 0
):
    """A random raw observation in the data contract's layout (uint8 images)."""
    g = torch.Generator().manual_seed(seed)
    shape = (batch, 3, f.image_height, f.image_width)
    img = lambda: torch.randint(0, 256, shape, generator=g, dtype=torch.uint8)
    return {
        "qpos": torch.randn(batch, f.state_dim, generator=g),
        "prev_qpos": torch.randn(batch, f.state_dim, generator=g),
        "images": {c: img() for c in f.cameras},
        "prev_images": {c: img() for c in prev_cameras},
        # read only by policies that ask (state_effort, grip_clock_seconds); one effort per
        # joint, as the bench reports them
        "effort": torch.randn(batch, f.state_dim, generator=g),
        "grip_seconds": torch.rand(batch, generator=g),
    }


def _count(module: nn.Module | None) -> int:
    return 0 if module is None else sum(p.numel() for p in module.parameters())


def summarize(policy: Policy, seed: int = 0) -> dict[str, Any]:
    """Run one `predict_action_chunk` at batch 1 and report what was measured."""
    policy.eval().reset()
    f = policy.features
    seen: dict[str, Any] = {}
    handles = []

    def record(key: str, use_input: bool):
        def hook(module, args, out) -> None:
            seen.setdefault(key, list((args[0] if use_input else out).shape[1:]))

        return hook

    # DP samples with its EMA copy: hook the networks that actually run
    dp_net = getattr(policy, "ema_model", None) or getattr(policy, "model", None)
    backbones = policy.backbones if dp_net is None else dp_net.backbones
    backbone_for = getattr(policy, "backbone_for", None) or backbones.__getitem__
    for key, bb in backbones.items():  # key: a camera, or "shared" (one ResNet for all)
        handles.append(bb.register_forward_hook(record(f"features.{key}", False)))
    feature_key = {
        c: next(k for k, b in backbones.items() if b is backbone_for(c)) for c in f.cameras
    }
    encoder = getattr(policy, "encoder", None)
    if encoder is not None:
        handles.append(encoder.register_forward_hook(record("encoder_input", True)))
    unet = None if dp_net is None else dp_net.unet
    if unet is not None:
        handles.append(unet.register_forward_hook(record("unet_output", False)))
    try:
        with torch.no_grad():
            chunk = policy.predict_action_chunk(dummy_observation(f, policy.prev_cameras, 1, seed))
    finally:
        for h in handles:
            h.remove()
    out: dict[str, Any] = {
        "policy": policy.name,
        "params": _count(policy) - _count(getattr(policy, "ema_model", None)),
        "params_backbones": sum(_count(b) for b in backbones.values()),
        "image": [3, f.image_height, f.image_width],
        "cameras": list(f.cameras),
        "features": {c: seen[f"features.{feature_key[c]}"] for c in f.cameras},
        "action_chunk": list(chunk.shape[1:]),
        "encoder_tokens": seen["encoder_input"][0] if "encoder_input" in seen else None,
        "cost_tokens": None,
        "cost_volume": None,
        "cnn_chain": None,
    }
    corr = getattr(policy, "correlation", None)
    if corr is not None:
        s = corr.last_shapes
        out.update(
            cost_tokens=s["cost_tokens"][0],
            cost_volume=s["cost_volume"],
            cnn_chain=s["cnn_chain"],
            cnn_paddings=list(corr.plan.paddings),
            cnn_channels=list(corr.plan.channels),
            cost_latents=s["latents"],
            params_correlation=_count(corr),
        )
    if unet is not None:
        out.update(
            params_unet=_count(unet),
            params_ema=_count(policy.ema_model),
            inference_steps=len(policy.scheduler.timesteps),
            scheduler=policy.config.scheduler,
        )
    return out


def summarize_profile(params: Params, name: str, seed: int = 0) -> dict[str, Any]:
    torch.manual_seed(seed)
    policy = make_policy(
        name, params.policy_config(name), features_from_params(params), None, params.inference
    )
    return {"profile": params.profile, **summarize(policy, seed)}
