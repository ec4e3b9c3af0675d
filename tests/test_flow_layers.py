"""The flows' shared layers: cross-attention, FlowBlock, timestep embedding, 3D sin-cos code."""

from __future__ import annotations

import pytest
import torch

from lato2.nn.cross import CrossAttention
from lato2.nn.flow_block import FlowBlock
from lato2.nn.masks import KeyPaddingMask
from lato2.nn.posenc import grid_positions, sincos_3d
from lato2.nn.timestep import TimestepEmbed


def test_cross_attention_ignores_padded_context_and_is_row_wise() -> None:
    torch.manual_seed(0)
    ca = CrossAttention(16, 2, context_dim=8, qk_norm=True)
    x, ctx = torch.randn(2, 5, 16), torch.randn(2, 7, 8)
    visible = torch.ones(2, 7, dtype=torch.bool)
    visible[1, 4:] = False
    out = ca(x, ctx, KeyPaddingMask(visible))
    ctx2 = ctx.clone()
    ctx2[1, 4:] = 100.0
    torch.testing.assert_close(ca(x, ctx2, KeyPaddingMask(visible)), out)
    torch.testing.assert_close(ca(x[1:, :3], ctx[1:, :4]), out[1:, :3], atol=1e-6, rtol=0)
    ctx2[1, 0] += 1.0  # a visible context row is read
    assert (ca(x, ctx2, KeyPaddingMask(visible))[1] - out[1]).abs().max() > 1e-4
    # query chunking (max_dense_n) gives the same rows
    torch.testing.assert_close(ca(x, ctx, KeyPaddingMask(visible), max_dense_n=2), out)


def test_fresh_flow_block_is_the_identity_and_then_reads_cond_and_context() -> None:
    torch.manual_seed(0)
    blk = FlowBlock(16, 2, cond_dim=8)
    x, cond, ctx = torch.randn(2, 5, 16), torch.randn(2, 8), torch.randn(2, 3, 16)
    assert torch.equal(blk(x, cond, ctx), x)
    with torch.no_grad():
        for p in blk.parameters():
            if not p.any():
                p.normal_(std=0.3)
    out = blk(x, cond, ctx)
    assert (blk(x, cond + 1, ctx) - out).abs().max() > 1e-3
    assert (blk(x, cond, ctx + 1) - out).abs().max() > 1e-3


def test_timestep_embed_separates_nearby_times() -> None:
    torch.manual_seed(0)
    emb = TimestepEmbed(32, freq_dim=64)
    e = emb(torch.tensor([0.5, 0.501, 0.5]))
    assert e.shape == (3, 32)
    torch.testing.assert_close(e[0], e[2])
    assert (e[0] - e[1]).abs().max() > 1e-3  # t is scaled by 1000 before the sinusoids


def test_sincos_3d_codes_are_distinct_per_cell() -> None:
    pos = grid_positions(4)
    assert pos.shape == (64, 3) and torch.equal(pos[5], torch.tensor([0, 1, 1]))
    code = sincos_3d(pos, 20)  # 3 frequencies per axis, 2 zero channels
    assert code.shape == (64, 20) and torch.equal(code[:, 18:], torch.zeros(64, 2))
    assert torch.cdist(code, code).fill_diagonal_(1.0).min() > 1e-2


def test_neighbour_attention_equals_masked_dense_attention() -> None:
    import torch.nn.functional as F

    from lato2.nn.layers import attend
    from lato2.nn.masks import NeighbourMask

    g = torch.Generator().manual_seed(0)
    b, h, n, d, k = 2, 3, 20, 8, 5
    q, kk, v = (torch.randn(b, h, n, d, generator=g) for _ in range(3))
    idx = torch.stack(
        [torch.stack([torch.randperm(n, generator=g)[:k] for _ in range(n)]) for _ in range(b)]
    )
    ok = torch.rand(b, n, k, generator=g) > 0.2
    ok[..., 0] = True
    m = NeighbourMask(idx, ok)
    ref = F.scaled_dot_product_attention(q, kk, v, attn_mask=m.rows(0, n))
    torch.testing.assert_close(attend(q, kk, v, m, 4096), ref, atol=1e-5, rtol=0)
    x = torch.rand(1, 30, 3, generator=g)
    valid = torch.ones(1, 30, dtype=torch.bool)
    valid[0, 25:] = False
    knn = NeighbourMask.knn(x, valid, 6)
    assert (knn.idx[0, :25, 0] == torch.arange(25)).all()  # oneself first
    assert (knn.idx[0, :25][knn.ok[0, :25]] < 25).all()  # never a padding key
    d = torch.cdist(x[0, :25], x[0, :25])
    assert torch.equal(
        knn.idx[0, :25].sort(1).values, d.topk(6, largest=False).indices.sort(1).values
    )


def test_flop_counter_counts_cpu_attention() -> None:
    """One self-attention layer: qkv and output projections plus QK^T and AV, forward and
    backward (torch's own counter alone misses the CPU attention kernel)."""
    from lato2.nn.flops import flop_counter
    from lato2.nn.layers import Attention

    b, n, d, h = 2, 50, 32, 4
    layer = Attention(d, h)
    x = torch.randn(b, n, d)
    with flop_counter() as fc:
        layer(x, None)
    linear = 2 * b * n * d * (3 * d) + 2 * b * n * d * d
    attention = 4 * b * n * n * d  # QK^T and AV, 2 FLOPs per multiply-add, summed over heads
    assert fc.get_total_flops() == linear + attention
    with flop_counter() as fc:
        layer(x.requires_grad_(), None).sum().backward()
    assert fc.get_total_flops() == 3 * linear + attention + int(2.5 * attention)


def test_token_share_is_one_for_centred_tokens_and_zero_for_copies() -> None:
    from lato2.nn.token_share import block_token_shares, token_share

    x = torch.randn(2, 6, 8)
    assert abs(token_share(x - x.mean(1, keepdim=True)) - 1.0) < 1e-6
    assert token_share(torch.randn(2, 1, 8).expand(2, 6, 8)) < 1e-9
    common = torch.randn(1, 1, 8) * 10
    assert 0.0 < token_share(x + common) < 0.2  # a large shared vector swamps the tokens
    valid = torch.ones(2, 6, dtype=torch.bool)
    valid[:, 4:] = False
    y = x.clone()
    y[:, 4:] = 1e3  # padding rows are not counted
    assert abs(token_share(y, valid) - token_share(x[:, :4])) < 1e-6
    blocks = torch.nn.ModuleList([torch.nn.Identity(), torch.nn.Identity()])
    shares = block_token_shares(blocks, lambda: [b(x + common) for b in blocks])
    assert len(shares) == 2 and shares[0] == shares[1] == token_share(x + common)


def test_the_logit_scale_lets_qk_norm_attention_single_out_one_key_among_thousands() -> None:
    """Under QK-RMSNorm alone an aligned key's logit is at most sqrt(head_dim): over 2,000
    keys its weight is a few percent and every query reads about the mean value (the
    collapse of a trained T-Flow's tokens). ``qk_logit_scale: 10`` starts the learned
    temperature where one key can win."""
    from lato2.nn.layers import attend, logit_scale_param, scaled_queries

    torch.manual_seed(0)
    d, n = 24, 2000
    k = torch.randn(1, 1, n, d)
    q = k[:, :, :1].clone()  # the query points the way of key 0
    v = torch.zeros(1, 1, n, 1)
    v[..., 0, 0] = 1.0  # the output is the weight on key 0
    norm = torch.nn.RMSNorm(d)
    plain = float(attend(norm(q), norm(k), v, None, 4096))
    scale = logit_scale_param(1, d, True, 10.0)
    sharp = float(attend(scaled_queries(norm(q), scale), norm(k), v, None, 4096))
    assert plain < 0.1 < 0.5 < sharp, (plain, sharp)
    with pytest.raises(ValueError, match="qk_norm"):
        logit_scale_param(1, d, False, 10.0)
