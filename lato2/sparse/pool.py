"""Pooling: points into voxels (the encoder's entry), and voxels into their parents."""

from __future__ import annotations

from typing import Literal

import torch
from torch import Tensor

from lato2.sparse.kernel_map import down_map
from lato2.sparse.tensor import SparseTensor, decode_keys, find_keys, voxel_keys

Reduce = Literal["mean", "max", "sum"]
_TORCH_REDUCE = {"mean": "mean", "max": "amax", "sum": "sum"}


def segment_reduce(values: Tensor, index: Tensor, size: int, reduce: Reduce) -> Tensor:
    """``out[j] = reduce(values[index == i])`` over rows; every j in [0, size) must be hit."""
    if reduce not in _TORCH_REDUCE:
        raise ValueError(f"reduce must be 'mean', 'max' or 'sum', got {reduce!r}")
    out = values.new_zeros(size, values.shape[1])
    idx = index[:, None].expand_as(values)
    return out.scatter_reduce(0, idx, values, _TORCH_REDUCE[reduce], include_self=False)


def scatter_pool(
    batch: Tensor,
    ijk: Tensor,
    feats: Tensor,
    res: int,
    batch_size: int | None = None,
    reduce: Reduce = "mean",
) -> tuple[SparseTensor, Tensor]:
    """Pool per-point features into the voxels that hold points.

    ``batch`` [P] is each point's sample, ``ijk`` [P,3] its voxel (``lato2.grid.voxelize``),
    ``feats`` [P,C]. Returns the SparseTensor of the unique occupied voxels (sorted by key, so
    batch-contiguous) with the mean/max of their points, and ``point_to_voxel`` [P] so voxel
    features can be gathered back to points (``st.feats[point_to_voxel]``)."""
    p = batch.shape[0]
    if ijk.shape != (p, 3) or feats.ndim != 2 or feats.shape[0] != p:
        raise ValueError(
            f"need batch [P], ijk [P,3], feats [P,C]; got {tuple(batch.shape)}, "
            f"{tuple(ijk.shape)}, {tuple(feats.shape)}"
        )
    if p and (bool((ijk < 0).any()) or bool((ijk >= res).any())):
        raise ValueError(f"voxel indices must lie in [0, {res}); clamp with lato2.grid.voxelize")
    if p and bool((batch < 0).any()):
        raise ValueError("batch indices must be >= 0")
    coords = torch.cat([batch[:, None].to(torch.int64), ijk.to(torch.int64)], dim=1)
    uniq, point_to_voxel = torch.unique(voxel_keys(coords, res), sorted=True, return_inverse=True)
    pooled = segment_reduce(feats, point_to_voxel, uniq.shape[0], reduce)
    st = SparseTensor(decode_keys(uniq, res), pooled, res, batch_size)
    return st, point_to_voxel


def downsample_pool(x: SparseTensor, reduce: Reduce = "mean") -> SparseTensor:
    """Mean/max/sum of each 2x2x2 block's active voxels, at ``unique(coords // 2)`` (the same
    voxels as ``down_conv3d``, so a residual skip lines up row for row)."""
    m = down_map(x)
    pooled = segment_reduce(x.feats, m.parent, m.coords.shape[0], reduce)
    return SparseTensor(m.coords, pooled, x.res // 2, x.batch_size, cache=m.cache, check=False)


def scatter_onto(x: SparseTensor, v: SparseTensor) -> Tensor:
    """Features of ``v`` on the rows of ``x`` (zero where ``x`` has a voxel ``v`` lacks);
    voxels of ``v`` that ``x`` lacks are dropped. Same res, same channels."""
    if x.res != v.res:
        raise ValueError(f"scatter_onto needs one res, got {x.res} and {v.res}")
    keys, order = torch.sort(voxel_keys(x.coords, x.res))
    pos, hit = find_keys(keys, voxel_keys(v.coords, v.res))
    out = v.feats.new_zeros(x.num_voxels, v.num_channels)
    return out.index_add(0, order[pos[hit]], v.feats[hit])
