"""Scatter-pooling of points into voxels, and block pooling to the parent grid."""

from __future__ import annotations

import pytest
import torch

from lato2.sparse import SparseTensor, downsample_pool, scatter_pool
from lato2.sparse.pool import scatter_onto
from lato2.sparse.testing import random_sparse


def _points(seed: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    batch = torch.sort(torch.randint(0, 3, (300,), generator=g)).values
    ijk = torch.randint(0, 4, (300, 3), generator=g)
    return batch, ijk, torch.randn(300, 5, generator=g)


@pytest.mark.parametrize("reduce", ["mean", "max", "sum"])
def test_scatter_pool_matches_python_reference(reduce: str) -> None:
    batch, ijk, feats = _points(0)
    # shuffle the points: pooling must not care about point order or batch grouping
    perm = torch.randperm(300, generator=torch.Generator().manual_seed(1))
    batch, ijk, feats = batch[perm], ijk[perm], feats[perm]
    st, p2v = scatter_pool(batch, ijk, feats, res=4, batch_size=3, reduce=reduce)

    groups: dict[tuple[int, ...], list[int]] = {}
    for i, key in enumerate(zip(batch.tolist(), *ijk.T.tolist(), strict=True)):
        groups.setdefault(key, []).append(i)
    assert st.num_voxels == len(groups) and st.batch_size == 3 and st.res == 4
    assert (st.coords[1:, 0] >= st.coords[:-1, 0]).all()
    for row, key in enumerate(map(tuple, st.coords.tolist())):
        members = feats[groups[key]]
        expect = {"mean": members.mean(0), "max": members.max(0).values, "sum": members.sum(0)}[
            reduce
        ]
        torch.testing.assert_close(st.feats[row], expect)
    # each point maps to the voxel holding it
    assert torch.equal(st.coords[p2v], torch.cat([batch[:, None], ijk], 1))


def test_scatter_pool_grad_and_errors() -> None:
    batch, ijk, feats = _points(2)
    f = feats.clone().requires_grad_(True)
    st, p2v = scatter_pool(batch, ijk, f, res=4)
    st.feats.sum().backward()
    counts = torch.bincount(p2v).float()
    torch.testing.assert_close(f.grad, (1.0 / counts[p2v])[:, None].expand(-1, 5))
    with pytest.raises(ValueError, match=r"\[0, 3\)"):
        scatter_pool(batch, ijk, feats, res=3)
    with pytest.raises(ValueError, match="need batch"):
        scatter_pool(batch, ijk[:, :2], feats, res=4)
    with pytest.raises(ValueError, match="reduce"):
        scatter_pool(batch, ijk, feats, res=4, reduce="median")


def test_downsample_pool_mean() -> None:
    x = random_sparse([50, 40], res=6, channels=3, seed=3, dtype=torch.float64)
    y = downsample_pool(x)
    assert y.res == 3
    for row, (b, i, j, k) in enumerate(y.coords.tolist()):
        c = x.coords
        m = (c[:, 0] == b) & (c[:, 1] // 2 == i) & (c[:, 2] // 2 == j) & (c[:, 3] // 2 == k)
        torch.testing.assert_close(y.feats[row], x.feats[m].mean(0))


def test_scatter_onto_adds_matching_voxels_and_drops_the_rest() -> None:
    x = SparseTensor(torch.tensor([[0, 1, 1, 1], [0, 2, 0, 0], [1, 0, 0, 3]]), torch.zeros(3, 2), 4)
    # v: one voxel of x's second row, one of its third, one x lacks (dropped)
    v_coords = torch.tensor([[0, 2, 0, 0], [0, 3, 3, 3], [1, 0, 0, 3]])
    v_feats = torch.tensor([[1.0, 2.0], [5.0, 5.0], [3.0, 4.0]], requires_grad=True)
    out = scatter_onto(x, SparseTensor(v_coords, v_feats, 4))
    torch.testing.assert_close(out, torch.tensor([[0.0, 0.0], [1.0, 2.0], [3.0, 4.0]]))
    out.sum().backward()
    torch.testing.assert_close(v_feats.grad, torch.tensor([[1.0, 1.0], [0.0, 0.0], [1.0, 1.0]]))
    with pytest.raises(ValueError, match="one res"):
        scatter_onto(x, SparseTensor(v_coords, v_feats, 8))
