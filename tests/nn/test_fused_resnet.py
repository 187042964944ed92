"""BatchNorm-folded / grouped ResNet trunks equal the trained trunks; the thread helper restores."""

from __future__ import annotations

import pytest
import torch

from corract.nn.fused_resnet import FusedBackbones, weights_key
from corract.nn.resnet import ResNetBackbone
from corract.nn.threads import intra_op_threads


def _trunk(layers: int, seed: int) -> ResNetBackbone:
    torch.manual_seed(seed)
    bb = ResNetBackbone(layers)
    with torch.no_grad():  # non-trivial BatchNorm statistics, so the fold is really exercised
        for m in bb.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.normal_(0.0, 0.2)
                m.running_var.uniform_(0.5, 2.0)
                m.weight.uniform_(0.5, 1.5)
                m.bias.normal_(0.0, 0.1)
    return bb.eval()


@pytest.mark.parametrize("layers", [3, 4])
@pytest.mark.parametrize("groups", [1, 3])
def test_fused_trunks_equal_the_originals(layers: int, groups: int) -> None:
    bbs = [_trunk(layers, s) for s in range(groups)]
    xs = [torch.randn(2, 3, 64, 96, generator=torch.Generator().manual_seed(s)) for s in range(3)]
    fused = FusedBackbones.from_backbones(bbs)
    with torch.no_grad():
        ref = [bb(x) for bb, x in zip(bbs, xs, strict=False)]
        out = fused.split(fused(torch.cat(xs[:groups], dim=1)))  # (B, G*3, H, W) in
    assert len(out) == groups
    for r, o in zip(ref, out, strict=True):
        assert o.shape == r.shape
        torch.testing.assert_close(o, r, rtol=1e-4, atol=1e-4 * r.abs().max().item())
    assert not any(k.startswith("_") for k in fused.state_dict())


def test_supports_and_errors() -> None:
    bb = _trunk(3, 0)
    assert FusedBackbones.supports([bb])
    assert not FusedBackbones.supports([bb, _trunk(4, 1)])  # depths differ
    assert not FusedBackbones.supports([ResNetBackbone(3, norm="group").eval()])
    assert not FusedBackbones.supports([bb.train()])
    with pytest.raises(ValueError, match="eval-mode BatchNorm"):
        FusedBackbones.from_backbones([bb])


def test_weights_key_tracks_in_place_updates_and_moves() -> None:
    bb = _trunk(3, 0)
    key = weights_key([bb])
    assert weights_key([bb]) == key
    with torch.no_grad():
        bb.layer1[0].conv1.weight.add_(1.0)  # an optimiser step is an in-place update
    assert weights_key([bb]) != key
    key = weights_key([bb])
    bb.load_state_dict(_trunk(3, 1).state_dict())
    assert weights_key([bb]) != key


def test_intra_op_threads_restores() -> None:
    torch.set_num_threads(2)
    with intra_op_threads(1):
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == 2
    with pytest.raises(RuntimeError), intra_op_threads(1):
        raise RuntimeError("boom")
    assert torch.get_num_threads() == 2
    with pytest.raises(ValueError, match=">= 1"), intra_op_threads(0):
        pass
