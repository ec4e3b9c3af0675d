"""SparseTensor construction, validation, layout, cache sharing and pruning."""

from __future__ import annotations

import pytest
import torch

from lato2.sparse import SparseTensor, subdivide, subm_conv3d, subm_kernel_map
from lato2.sparse.testing import random_sparse


def test_from_list_layout_and_dense() -> None:
    c0 = torch.tensor([[0, 0, 0], [1, 2, 3]])
    c1 = torch.tensor([[3, 3, 3]])
    f0, f1 = torch.tensor([[1.0], [2.0]]), torch.tensor([[5.0]])
    x = SparseTensor.from_list([c0, c1], [f0, f1], res=4)
    assert x.batch_size == 2 and x.num_voxels == 3 and x.num_channels == 1
    assert x.layout.tolist() == [0, 2, 3]
    assert x.coords[:, 0].tolist() == [0, 0, 1]
    d = x.to_dense()
    assert d.shape == (2, 1, 4, 4, 4)
    assert d[0, 0, 1, 2, 3] == 2.0 and d[1, 0, 3, 3, 3] == 5.0 and d.sum() == 8.0


def test_empty_sample_in_layout() -> None:
    x = SparseTensor(torch.tensor([[0, 1, 1, 1], [2, 0, 0, 0]]), torch.ones(2, 3), 2, 4)
    assert x.layout.tolist() == [0, 1, 1, 2, 2]


def test_from_unsorted_returns_permutation() -> None:
    coords = torch.tensor([[1, 0, 0, 0], [0, 1, 0, 0], [1, 1, 1, 1], [0, 0, 0, 1]])
    feats = torch.arange(4.0)[:, None]
    x, perm = SparseTensor.from_unsorted(coords, feats, res=2)
    assert x.coords[:, 0].tolist() == [0, 0, 1, 1]
    assert torch.equal(x.feats, feats[perm]) and torch.equal(x.coords, coords[perm])


@pytest.mark.parametrize(
    ("coords", "feats", "match"),
    [
        (torch.zeros(2, 3, dtype=torch.long), torch.zeros(2, 1), r"\[N,4\]"),
        (torch.zeros(2, 4), torch.zeros(2, 1), "int32 or int64"),
        (torch.zeros(2, 4, dtype=torch.long), torch.zeros(3, 1), "feats must be"),
        (torch.tensor([[0, 0, 0, 4]]), torch.zeros(1, 1), r"\[0, 4\)"),
        (torch.tensor([[0, -1, 0, 0]]), torch.zeros(1, 1), r"\[0, 4\)"),
        (torch.tensor([[1, 0, 0, 0], [0, 0, 0, 0]]), torch.zeros(2, 1), "contiguous"),
    ],
)
def test_validation_errors(coords: torch.Tensor, feats: torch.Tensor, match: str) -> None:
    with pytest.raises((ValueError, TypeError), match=match):
        SparseTensor(coords, feats, res=4)


def test_batch_index_out_of_range() -> None:
    with pytest.raises(ValueError, match="batch index"):
        SparseTensor(torch.tensor([[0, 0, 0, 0], [2, 0, 0, 0]]), torch.zeros(2, 1), 4, 2)


def test_replace_shares_cache_and_checks_shape() -> None:
    x = random_sparse([10, 5], res=4, channels=2)
    y = x.replace(x.feats * 2)
    assert y.cache is x.cache and y.coords is x.coords
    with pytest.raises(ValueError, match="replace needs"):
        x.replace(torch.zeros(3, 2))
    z = x.to(torch.float64)
    assert z.dtype == torch.float64 and z.coords.dtype == x.coords.dtype and z.cache is x.cache


def test_prune_keeps_cache_consistent() -> None:
    x = random_sparse([40, 30], res=5, channels=3, seed=1)
    w = torch.randn(27, 3, 2)
    subm_conv3d(x, w)  # fills the cache of x
    keep = torch.arange(x.num_voxels) % 3 != 0
    p = x.prune(keep)
    assert p.cache is not x.cache and ("subm", 3) not in p.cache
    assert torch.equal(p.coords, x.coords[keep]) and torch.equal(p.feats, x.feats[keep])
    assert p.layout.tolist() == [0, int(keep[:40].sum()), int(keep.sum())]
    fresh = SparseTensor(x.coords[keep].clone(), x.feats[keep].clone(), x.res)
    torch.testing.assert_close(subm_conv3d(p, w).feats, subm_conv3d(fresh, w).feats)
    assert subm_kernel_map(p).num_pairs == subm_kernel_map(fresh).num_pairs
    with pytest.raises(ValueError, match="bool mask"):
        x.prune(torch.ones(3, dtype=torch.bool))


def test_subdivide_children_coords() -> None:
    x = SparseTensor(torch.tensor([[0, 1, 0, 2], [1, 0, 0, 0]]), torch.tensor([[1.0], [2.0]]), 3)
    y = subdivide(x)
    assert y.res == 6 and y.batch_size == 2 and y.num_voxels == 16
    expect = {(0, 2 + a, 0 + b, 4 + c) for a in (0, 1) for b in (0, 1) for c in (0, 1)} | {
        (1, a, b, c) for a in (0, 1) for b in (0, 1) for c in (0, 1)
    }
    assert {tuple(r) for r in y.coords.tolist()} == expect
    assert y.coords[:8, 0].eq(0).all() and y.coords[8:, 0].eq(1).all()
    assert torch.equal(y.feats[:8], torch.ones(8, 1)) and torch.equal(
        y.feats[8:], 2 * torch.ones(8, 1)
    )
    # parent-major: child row 8*i + slot has coords 2*parent + offset(slot), slot x-major
    assert y.coords[1].tolist() == [0, 2, 0, 5] and y.coords[4].tolist() == [0, 3, 0, 4]
    assert subdivide(x).cache is y.cache  # one cache for every tensor on the children


def test_find_keys_positions_and_hits() -> None:
    from lato2.sparse.tensor import find_keys

    keys = torch.tensor([2, 5, 9])
    pos, hit = find_keys(keys, torch.tensor([[5, 3], [9, 12]]))
    assert torch.equal(hit, torch.tensor([[True, False], [True, False]]))
    assert torch.equal(pos[hit], torch.tensor([1, 2]))
    assert bool((pos >= 0).all()) and bool((pos < 3).all())  # clamped: safe to gather with
    pos, hit = find_keys(keys[:0], torch.tensor([1, 2]))
    assert not bool(hit.any()) and pos.shape == (2,)
