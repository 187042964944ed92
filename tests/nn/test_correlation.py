"""Cost volume against a brute-force loop; the cost-CNN rule; the correlation net's shapes."""

from __future__ import annotations

import pytest
import torch

from corract.nn.correlation import CorrelationNet, cost_cnn_plan, cost_volume


@pytest.mark.parametrize("scale", [True, False])
def test_cost_volume_equals_brute_force(scale: bool) -> None:
    g = torch.Generator().manual_seed(0)
    b, c, h, w = 2, 5, 3, 4
    f_t, f_prev = torch.randn(b, c, h, w, generator=g), torch.randn(b, c, h, w, generator=g)
    vol = cost_volume(f_t, f_prev, scale=scale)
    assert vol.shape == (b, h, w, h, w)
    ref = torch.zeros(b, h, w, h, w)
    for n in range(b):
        for i in range(h):
            for j in range(w):
                for k in range(h):
                    for m in range(w):
                        dot = sum(float(f_t[n, ch, i, j] * f_prev[n, ch, k, m]) for ch in range(c))
                        ref[n, i, j, k, m] = dot / c**0.5 if scale else dot
    torch.testing.assert_close(vol, ref, rtol=1e-5, atol=1e-5)


def test_cost_cnn_plan_reproduces_the_paper_table() -> None:
    plan = cost_cnn_plan(15, 20, 512)
    assert plan.paddings == (2, 2, 3)
    assert plan.channels == (128, 256, 512)  # d/4, d/2, d
    assert plan.shapes == ((15, 20), (7, 10), (3, 5), (2, 3))


@pytest.mark.parametrize(
    ("hw", "shapes"),
    [((6, 8), ((6, 8), (3, 4), (2, 3))), ((3, 4), ((3, 4), (2, 3))), ((12, 16), None)],
)
def test_cost_cnn_plan_other_sizes_shrink_to_a_small_grid(hw, shapes) -> None:
    plan = cost_cnn_plan(*hw, 64)
    if shapes is not None:
        assert plan.shapes == shapes
    final = plan.shapes[-1]
    assert min(final) >= 2 and max(final) <= 4
    assert plan.channels[-1] == 64
    with pytest.raises(ValueError, match="cannot shrink"):
        cost_cnn_plan(*hw, 64, n_layers=6)


def test_correlation_net_shapes_and_gradients() -> None:
    torch.manual_seed(0)
    net = CorrelationNet((6, 8), d=32, n_heads=4, dim_ff=64, n_latents=2, n_blocks=2, dropout=0.0)
    f_t = torch.randn(2, 16, 6, 8, requires_grad=True)
    tokens, pos = net(f_t, torch.randn(2, 16, 6, 8))
    assert tokens.shape == pos.shape == (2, 6 * 8 * 2, 32)
    s = net.last_shapes
    assert s["cost_volume"] == [6, 8, 6, 8]
    assert s["cnn_chain"] == [[6, 8], [3, 4], [2, 3]]
    assert s["latents"] == [6, 8, 2, 32]
    tokens.sum().backward()
    assert f_t.grad is not None and f_t.grad.abs().sum() > 0


def test_spatial_attention_mixes_along_rows_and_columns_only_through_blocks() -> None:
    # With no spatial blocks, a location's tokens depend only on its own cost map (its F_t row);
    # with blocks, changing one F_t location changes tokens at other locations.
    torch.manual_seed(0)
    f_prev = torch.randn(1, 8, 3, 4)
    f_t = torch.randn(1, 8, 3, 4)
    f_t2 = f_t.clone()
    f_t2[0, :, 0, 0] += 1.0  # perturb location (0, 0) of the current frame
    for n_blocks, mixes in ((0, False), (1, True)):
        net = CorrelationNet((3, 4), d=16, n_heads=2, dim_ff=32, n_blocks=n_blocks, dropout=0.0)
        net.eval()
        with torch.no_grad():
            a = net(f_t, f_prev)[0].view(2, 3, 4, 16)  # (L, H, W, d)
            b = net(f_t2, f_prev)[0].view(2, 3, 4, 16)
        changed = (a - b).abs().amax(dim=(0, 3)) > 1e-6  # (H, W)
        assert bool(changed[0, 0])
        assert bool(changed[1:, 1:].any()) == mixes


def test_attention_equals_torch_multihead_attention() -> None:
    from corract.nn.transformer import Attention

    torch.manual_seed(0)
    ref = torch.nn.MultiheadAttention(16, 4, batch_first=True)
    mine = Attention(16, 4)
    w, b = ref.in_proj_weight.detach(), ref.in_proj_bias.detach()
    with torch.no_grad():
        for i, lin in enumerate((mine.q_proj, mine.k_proj, mine.v_proj)):
            lin.weight.copy_(w[16 * i : 16 * (i + 1)])
            lin.bias.copy_(b[16 * i : 16 * (i + 1)])
        mine.out_proj.weight.copy_(ref.out_proj.weight)
        mine.out_proj.bias.copy_(ref.out_proj.bias)
    q, k, v = torch.randn(2, 5, 16), torch.randn(2, 7, 16), torch.randn(2, 7, 16)
    pad = torch.zeros(2, 7, dtype=torch.bool)
    pad[0, -3:] = True
    expect = ref(q, k, v, key_padding_mask=pad, need_weights=False)[0]
    torch.testing.assert_close(mine(q, k, v, key_padding_mask=pad)[0], expect)
