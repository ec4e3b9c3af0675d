"""Neighbour maps of a voxel set, computed once per (coords, kernel) and cached on the tensor.

Keys are sorted int64 codes of (batch, x, y, z) with a spatial margin, so a kernel offset is a
constant added to every key, and one ``searchsorted`` over ``[N, K^3]`` shifted keys finds all
neighbours. Offsets are enumerated x-major, like the flattened ``(kx, ky, kz)`` of a
``torch.nn.Conv3d`` weight, so weights convert by a permute (see ``conv.py``).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import torch
from torch import Tensor

from lato2.sparse.tensor import SparseTensor, decode_keys, find_keys, voxel_keys


def kernel_offsets(kernel_size: int, device: torch.device | None = None) -> Tensor:
    """int64 ``[K^3, 3]`` offsets in -(K//2)..K//2, x-major (Conv3d weight order)."""
    h = kernel_size // 2
    rng = range(-h, h + 1)
    return torch.tensor(list(itertools.product(rng, repeat=3)), dtype=torch.int64, device=device)


@dataclass(frozen=True)
class SubmKernelMap:
    """Neighbours of every row for a centred K^3 kernel.

    ``nbr[o, k]`` is the input row at ``coords[o] + offset_k``, or ``N`` (a zero pad row) where
    that voxel is inactive. ``pairs[k] = (in_rows, out_rows)`` lists the hits of offset k; out
    rows are unique within one offset, so scatter-adds are deterministic on any device."""

    nbr: Tensor
    pairs: tuple[tuple[Tensor, Tensor], ...]

    @property
    def num_pairs(self) -> int:
        return sum(int(o.numel()) for _, o in self.pairs)


def _sorted_keys_checked(x: SparseTensor, margin: int) -> tuple[Tensor, Tensor]:
    keys = x.keys(margin)
    sorted_keys, perm = torch.sort(keys, stable=True)
    if sorted_keys.numel() > 1 and bool((sorted_keys[1:] == sorted_keys[:-1]).any()):
        raise ValueError("SparseTensor has duplicate voxels; coords must be unique")
    return sorted_keys, perm


def _build_subm(x: SparseTensor, kernel_size: int) -> SubmKernelMap:
    h = kernel_size // 2
    n = x.num_voxels
    sorted_keys, perm = _sorted_keys_checked(x, h)
    r = x.res + 2 * h
    off = kernel_offsets(kernel_size, x.coords.device)
    delta = (off[:, 0] * r + off[:, 1]) * r + off[:, 2]
    query = x.keys(h)[:, None] + delta[None, :]
    if n == 0:
        nbr = torch.empty(0, len(delta), dtype=torch.int64, device=x.coords.device)
        empty = nbr.new_empty(0)
        return SubmKernelMap(nbr, tuple((empty, empty) for _ in range(len(delta))))
    pos, hit = find_keys(sorted_keys, query)
    nbr = torch.where(hit, perm[pos], torch.full_like(pos, n))
    k_idx, out_rows = torch.nonzero(hit.T, as_tuple=True)  # grouped by offset, rows ascending
    counts = torch.bincount(k_idx, minlength=len(delta)).tolist()
    in_rows = nbr[out_rows, k_idx]
    pairs = tuple(zip(in_rows.split(counts), out_rows.split(counts), strict=True))
    return SubmKernelMap(nbr, pairs)


def subm_kernel_map(x: SparseTensor, kernel_size: int = 3) -> SubmKernelMap:
    """Cached neighbour map for a submanifold conv (outputs at the input voxels)."""
    if kernel_size < 1 or kernel_size % 2 == 0:
        raise ValueError(f"submanifold kernel_size must be odd, got {kernel_size}")
    return x.cached(("subm", kernel_size), lambda: _build_subm(x, kernel_size))


@dataclass(frozen=True)
class DownMap:
    """The 2x2x2-stride-2 parent of every row.

    ``coords`` are the unique parent coords at res/2 (sorted by key, so batch-contiguous);
    row i's parent is ``parent[i]`` and its slot in the parent's 2x2x2 block is ``child[i]``
    = (x%2)*4 + (y%2)*2 + z%2 (x-major, the Conv3d kernel order). ``cache`` is the cache of
    every tensor on the parent voxels, so a conv branch and a pooled skip share kernel maps."""

    coords: Tensor
    parent: Tensor
    child: Tensor
    cache: dict = field(default_factory=dict)


def _build_down(x: SparseTensor) -> DownMap:
    _sorted_keys_checked(x, 0)
    c = x.coords.to(torch.int64)
    half = torch.cat([c[:, :1], c[:, 1:] // 2], dim=1)
    keys = voxel_keys(half, x.res // 2)
    uniq, parent = torch.unique(keys, sorted=True, return_inverse=True)
    coords = decode_keys(uniq, x.res // 2).to(x.coords.dtype)
    m = c[:, 1:] % 2
    child = m[:, 0] * 4 + m[:, 1] * 2 + m[:, 2]
    return DownMap(coords, parent, child)


def down_map(x: SparseTensor) -> DownMap:
    """Cached map from the voxels of ``x`` to their parents at half resolution."""
    if x.res % 2:
        raise ValueError(f"stride-2 downsampling needs an even res, got {x.res}")
    return x.cached(("down", 2), lambda: _build_down(x))


def child_offsets(device: torch.device | None = None) -> Tensor:
    """int64 ``[8, 3]`` child offsets in {0,1}^3, x-major (slot = ox*4 + oy*2 + oz)."""
    return torch.tensor(list(itertools.product((0, 1), repeat=3)), dtype=torch.int64, device=device)
