"""Sparse attention against per-sample / per-window dense SDPA references."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from lato2.sparse import (
    SparseCrossAttention,
    SparseSelfAttention,
    SparseTensor,
    grouped_attention,
    window_partition,
)
from lato2.sparse.attention import _plan
from lato2.sparse.testing import random_sparse


def _dense_self(attn: SparseSelfAttention, feats: torch.Tensor) -> torch.Tensor:
    """Reference: the module's math on one group of tokens, unbatched."""
    n, c = feats.shape
    q, k, v = attn.qkv(feats).reshape(n, 3, attn.num_heads, -1).permute(1, 2, 0, 3)
    o = F.scaled_dot_product_attention(q, k, v).permute(1, 0, 2).reshape(n, c)
    return attn.proj(o)


def test_full_attention_matches_dense_per_sample() -> None:
    x = random_sparse([17, 40, 3], res=8, channels=8, seed=0, dtype=torch.float64)
    attn = SparseSelfAttention(8, num_heads=2).double()
    out = attn(x)
    for b in range(3):
        s = slice(int(x.layout[b]), int(x.layout[b + 1]))
        torch.testing.assert_close(out.feats[s], _dense_self(attn, x.feats[s]))


@pytest.mark.parametrize("shift", [0, 2])
def test_window_attention_matches_dense_per_window(shift: int) -> None:
    x = random_sparse([120, 90], res=8, channels=8, seed=1, dtype=torch.float64)
    attn = SparseSelfAttention(8, num_heads=2, window=4, shift=shift).double()
    out = attn(x)
    c = x.coords
    win = torch.cat([c[:, :1], (c[:, 1:] + shift) // 4], 1)
    cells = torch.unique(win, dim=0)
    assert cells.shape[0] > 2
    for cell in cells:
        rows = torch.nonzero((win == cell).all(1)).flatten()
        torch.testing.assert_close(out.feats[rows], _dense_self(attn, x.feats[rows]))
    perm, off = window_partition(x, 4, shift)
    assert off[-1] == x.num_voxels and len(off) == cells.shape[0] + 1
    assert torch.equal(torch.sort(perm).values, torch.arange(x.num_voxels))


def test_plan_does_not_pad_a_short_group_to_a_long_one() -> None:
    """Groups of 100, 95 and 20 tokens: the two long ones share a call (each fills >= 80% of
    the padded slot), the short one gets its own, and every group is planned exactly once."""
    lens = torch.tensor([20, 100, 95])
    calls = _plan(lens, lens, heads=2, max_scores=1 << 20)
    groups = [sorted(c[:, 0].tolist()) for c in calls]
    assert groups == [[1, 2], [0]]
    assert [sorted(g for c in calls for g in c[:, 0].tolist())] == [[0, 1, 2]]
    assert [len(c) for c in _plan(lens, lens, 2, 1 << 20, min_fill=0.0)] == [3]


def test_chunked_plan_equals_one_call() -> None:
    """A tiny score budget forces bucketing and query splitting; the result must not move."""
    g = torch.Generator().manual_seed(2)
    q_off = torch.tensor([0, 30, 31, 31, 75])
    k_off = torch.tensor([0, 10, 40, 40, 41])
    q = torch.randn(75, 2, 4, generator=g, dtype=torch.float64)
    k = torch.randn(41, 2, 4, generator=g, dtype=torch.float64)
    v = torch.randn(41, 2, 3, generator=g, dtype=torch.float64)
    big = grouped_attention(q, k, v, q_off, k_off)
    small = grouped_attention(q, k, v, q_off, k_off, max_scores=64)
    torch.testing.assert_close(small, big)
    for gi in range(4):
        qs, ks = (
            slice(int(q_off[gi]), int(q_off[gi + 1])),
            slice(int(k_off[gi]), int(k_off[gi + 1])),
        )
        if qs.stop > qs.start:
            ref = F.scaled_dot_product_attention(
                q[qs].transpose(0, 1), k[ks].transpose(0, 1), v[ks].transpose(0, 1)
            ).transpose(0, 1)
            torch.testing.assert_close(big[qs], ref)


def test_queries_without_keys_raise() -> None:
    q = torch.zeros(3, 1, 2)
    k = torch.zeros(2, 1, 2)
    with pytest.raises(ValueError, match="no keys"):
        grouped_attention(q, k, k, torch.tensor([0, 1, 3]), torch.tensor([0, 2, 2]))


def test_cross_attention_per_sample_isolation_and_reference() -> None:
    x = random_sparse([25, 14], res=8, channels=8, seed=3, dtype=torch.float64)
    lat = random_sparse([9, 6], res=4, channels=6, seed=4, dtype=torch.float64)
    xattn = SparseCrossAttention(8, num_heads=2, context_dim=6).double()
    out = xattn(x, lat)

    changed = lat.feats.clone()
    changed[lat.layout[1] :] += 5.0
    out2 = xattn(x, lat.replace(changed))
    n0 = int(x.layout[1])
    assert torch.equal(out.feats[:n0], out2.feats[:n0])
    assert not torch.allclose(out.feats[n0:], out2.feats[n0:])

    for b in range(2):
        qs = slice(int(x.layout[b]), int(x.layout[b + 1]))
        ks = slice(int(lat.layout[b]), int(lat.layout[b + 1]))
        q = xattn.q(x.feats[qs]).reshape(-1, 2, 4).transpose(0, 1)
        k, v = xattn.kv(lat.feats[ks]).reshape(-1, 2, 2, 4).permute(1, 2, 0, 3)
        ref = xattn.proj(F.scaled_dot_product_attention(q, k, v).transpose(0, 1).reshape(-1, 8))
        torch.testing.assert_close(out.feats[qs], ref)

    dense_ctx = torch.randn(2, 5, 6, dtype=torch.float64)
    token = torch.arange(10)
    coords = torch.stack([token // 5, token % 5, 0 * token, 0 * token], 1)
    as_sparse = SparseTensor(coords, dense_ctx.reshape(10, 6), res=5)
    torch.testing.assert_close(xattn(x, dense_ctx).feats, xattn(x, as_sparse).feats)
    with pytest.raises(ValueError, match="batch size"):
        xattn(x, torch.randn(3, 5, 6, dtype=torch.float64))


def test_attention_backward_is_finite_with_padding() -> None:
    x = random_sparse([30, 2, 11], res=8, channels=8, seed=5)
    f = x.feats.clone().requires_grad_(True)
    for attn in (SparseSelfAttention(8, 2), SparseSelfAttention(8, 2, window=3, shift=1)):
        attn(x.replace(f)).feats.square().sum().backward()
        assert torch.isfinite(f.grad).all() and f.grad.abs().sum() > 0
        assert all(torch.isfinite(p.grad).all() for p in attn.parameters())
