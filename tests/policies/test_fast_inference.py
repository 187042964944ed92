"""ACT / corract inference shortcuts (folded backbones, one-thread correlation) change no output."""

from __future__ import annotations

import pytest
import torch

from corract.config import load_params
from corract.policies import make_policy


def _policy(name: str, features):
    torch.manual_seed(0)
    p = load_params(profile="smoke")
    policy = make_policy(name, p.policy_config(name), features, None, p.inference)
    with torch.no_grad():  # non-trivial BatchNorm statistics, as after training
        for m in policy.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.normal_(0.0, 0.2)
                m.running_var.uniform_(0.5, 2.0)
                m.bias.normal_(0.0, 0.1)
    return policy.eval()


def _rollout(policy, frames, qpos, cam) -> tuple[list, list]:
    """Chunks and selected actions over a stream where prev frame of t = frame of t - 1."""
    policy.reset()
    chunks, actions = [], []
    for t in range(1, len(frames)):
        obs = {"qpos": qpos[t], "images": frames[t], "prev_images": {cam: frames[t - 1][cam]}}
        chunks.append(policy.predict_action_chunk(obs))
        actions.append(policy.select_action(obs))
    return chunks, actions


@pytest.mark.parametrize("name", ["act", "corract"])
def test_fast_inference_equals_the_reference_path(name, smoke_features, make_batch) -> None:
    f = smoke_features
    policy = _policy(name, f)
    batches = [make_batch(f, 1, seed=s) for s in range(4)]
    frames, qpos = [b["images"] for b in batches], [b["qpos"] for b in batches]
    cam = f.correlation_camera
    keys = list(policy.state_dict())
    policy.fast_inference = False
    ref = _rollout(policy, frames, qpos, cam)
    policy.fast_inference = True
    torch.set_num_threads(2)  # so the one-thread correlation block really switches
    fast = _rollout(policy, frames, qpos, cam)
    assert torch.get_num_threads() == 2
    assert policy._folded is not None  # the shortcut ran
    for r, o in zip(ref[0] + ref[1], fast[0] + fast[1], strict=True):
        torch.testing.assert_close(o, r, rtol=1e-4, atol=1e-5)
    assert list(policy.state_dict()) == keys  # the folded copies are not part of the model

    # a weight update (an optimiser step, load_state_dict) must reach the next inference call
    with torch.no_grad():
        policy.backbones[cam].layer1[0].conv1.weight.mul_(1.5)
    new = _rollout(policy, frames, qpos, cam)
    policy.fast_inference = False
    new_ref = _rollout(policy, frames, qpos, cam)
    for r, o in zip(new_ref[0], new[0], strict=True):
        torch.testing.assert_close(o, r, rtol=1e-4, atol=1e-5)
    assert not torch.allclose(new_ref[0][0], ref[0][0])
    policy.train()
    assert policy._folded is None


def test_training_never_takes_the_fast_path(smoke_features, make_batch) -> None:
    policy = _policy("corract", smoke_features).train()
    batch = make_batch(smoke_features, 2, prev_cameras=policy.prev_cameras)
    assert not policy.fast_path()
    torch.manual_seed(1)
    loss = policy.compute_loss(batch)["loss"]
    loss.backward()
    assert policy._folded is None
    assert all(p.grad is not None for p in policy.backbones.parameters())
    policy.eval()
    assert not policy.fast_path()  # eval, but autograd on (validation loss): the trained modules
    with torch.no_grad():
        assert policy.fast_path()


def test_backbone_hooks_see_the_trained_modules(smoke_features, make_batch) -> None:
    policy = _policy("act", smoke_features)
    seen = []
    cam = smoke_features.cameras[0]
    handle = policy.backbones[cam].register_forward_hook(lambda m, a, o: seen.append(o.shape))
    obs = {k: v for k, v in make_batch(smoke_features, 1).items() if not k.startswith("action")}
    policy.predict_action_chunk(obs)
    assert len(seen) == 1 and policy._folded is None
    handle.remove()
    policy.predict_action_chunk(obs)
    assert len(seen) == 1 and policy._folded is not None
