"""The one sparse voxel tensor type of lato2.

A ``SparseTensor`` is a set of active voxels: int coords ``[N,4]`` = (batch, x, y, z), with
x, y, z in ``[0, res)``, and features ``[N,C]``. Rows are contiguous per batch element (batch
index non-decreasing), as in TRELLIS, so per-sample attention is a set of row ranges; within a
sample the row order is free (every op is row-order equivariant). Voxels must be unique.

Derived index structures (kernel maps, window partitions, the batch layout) depend only on the
coords, so they live in ``cache``: a dict shared by every tensor made with ``replace`` (same
coords, new features). Layers at one resolution therefore compute their neighbour maps once.
There is no global state: the cache travels with the coords.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Sequence
from typing import Any

import torch
from torch import Tensor


def voxel_keys(coords: Tensor, res: int, margin: int = 0) -> Tensor:
    """One int64 key per row, ordered like (batch, x, y, z) lexicographically.

    ``margin`` pads each spatial axis on both sides, so that keys of coords shifted by up to
    ``margin`` are still unique and never alias a neighbouring row or sample; a shift of
    (dx, dy, dz) then adds ``(dx*R + dy)*R + dz`` with ``R = res + 2*margin``.
    """
    r = res + 2 * margin
    c = coords.to(torch.int64)
    return ((c[:, 0] * r + c[:, 1] + margin) * r + c[:, 2] + margin) * r + c[:, 3] + margin


def find_keys(sorted_keys: Tensor, query: Tensor) -> tuple[Tensor, Tensor]:
    """Position in ``sorted_keys`` (ascending, unique) of each ``query`` key, and whether it
    is there. Positions are clamped into range, so they are meaningful only where found."""
    if sorted_keys.numel() == 0:
        return torch.zeros_like(query), torch.zeros_like(query, dtype=torch.bool)
    pos = torch.searchsorted(sorted_keys, query).clamp_(max=sorted_keys.numel() - 1)
    return pos, sorted_keys[pos] == query


def decode_keys(keys: Tensor, res: int) -> Tensor:
    """Inverse of ``voxel_keys`` with margin 0: int64 coords ``[N,4]``."""
    z = keys % res
    y = (keys // res) % res
    x = (keys // (res * res)) % res
    b = keys // (res * res * res)
    return torch.stack([b, x, y, z], dim=1)


class SparseTensor:
    """Active voxels (coords ``[N,4]``, feats ``[N,C]``) of a batch of ``res``^3 grids."""

    __slots__ = ("coords", "feats", "res", "batch_size", "cache")

    def __init__(
        self,
        coords: Tensor,
        feats: Tensor,
        res: int,
        batch_size: int | None = None,
        *,
        cache: dict[Hashable, Any] | None = None,
        check: bool = True,
    ) -> None:
        """``check=False`` skips the (syncing) validation; only ops that derive coords from
        an already valid tensor use it."""
        if batch_size is None:
            batch_size = int(coords[:, 0].max().item()) + 1 if coords.shape[0] else 1
        self.coords = coords
        self.feats = feats
        self.res = int(res)
        self.batch_size = int(batch_size)
        self.cache: dict[Hashable, Any] = {} if cache is None else cache
        if check:
            self._validate()

    def _validate(self) -> None:
        c, f = self.coords, self.feats
        if c.ndim != 2 or c.shape[1] != 4:
            raise ValueError(f"coords must be [N,4] (batch,x,y,z), got {tuple(c.shape)}")
        if c.dtype not in (torch.int32, torch.int64):
            raise TypeError(f"coords must be int32 or int64, got {c.dtype}")
        if f.ndim != 2 or f.shape[0] != c.shape[0]:
            raise ValueError(f"feats must be [N,C] with N={c.shape[0]}, got {tuple(f.shape)}")
        if f.device != c.device:
            raise ValueError(f"coords on {c.device} but feats on {f.device}")
        if self.res < 1 or self.batch_size < 1:
            raise ValueError(f"res and batch_size must be >= 1, got {self.res}, {self.batch_size}")
        if c.shape[0] == 0:
            return
        if bool((c[:, 1:] < 0).any()) or bool((c[:, 1:] >= self.res).any()):
            raise ValueError(f"spatial coords must lie in [0, {self.res})")
        b = c[:, 0]
        if bool((b < 0).any()) or bool((b >= self.batch_size).any()):
            raise ValueError(f"batch index must lie in [0, {self.batch_size})")
        if bool((b[1:] < b[:-1]).any()):
            raise ValueError(
                "rows must be contiguous per batch element (non-decreasing batch index); "
                "build with SparseTensor.from_unsorted or from_list"
            )

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_list(cls, coords: Sequence[Tensor], feats: Sequence[Tensor], res: int) -> SparseTensor:
        """Batch per-sample ``[n_i,3]`` coords and ``[n_i,C]`` feats (sample i gets batch i)."""
        if len(coords) != len(feats) or not coords:
            raise ValueError("need as many coords as feats tensors, at least one")
        rows = []
        for i, c in enumerate(coords):
            if c.ndim != 2 or c.shape[1] != 3:
                raise ValueError(f"sample {i}: coords must be [n,3], got {tuple(c.shape)}")
            b = torch.full((c.shape[0], 1), i, dtype=c.dtype, device=c.device)
            rows.append(torch.cat([b, c], dim=1))
        return cls(torch.cat(rows), torch.cat(list(feats)), res, batch_size=len(coords))

    @classmethod
    def from_unsorted(
        cls, coords: Tensor, feats: Tensor, res: int, batch_size: int | None = None
    ) -> tuple[SparseTensor, Tensor]:
        """Stable-sort rows by batch index; returns the tensor and the row permutation used
        (``new_row = old_rows[perm]``), so callers can reorder anything aligned to the rows."""
        perm = torch.argsort(coords[:, 0], stable=True)
        return cls(coords[perm], feats[perm], res, batch_size), perm

    # ------------------------------------------------------------------ derived tensors
    def replace(self, feats: Tensor) -> SparseTensor:
        """Same voxels (and shared cache), new features."""
        if feats.ndim != 2 or feats.shape[0] != self.coords.shape[0]:
            raise ValueError(
                f"replace needs feats [{self.coords.shape[0]},C], got {tuple(feats.shape)}"
            )
        return SparseTensor(
            self.coords, feats, self.res, self.batch_size, cache=self.cache, check=False
        )

    def apply(self, fn: Callable[[Tensor], Tensor]) -> SparseTensor:
        """Feature-wise op (linear, norm, activation): voxels unchanged."""
        return self.replace(fn(self.feats))

    def prune(self, keep: Tensor) -> SparseTensor:
        """Keep the rows where the bool mask ``keep`` [N] is True.

        The kernel maps of the old coords do not describe the new ones, so the result starts
        with a fresh cache; the row order (hence batch contiguity) is preserved."""
        if keep.dtype != torch.bool or keep.shape != (self.coords.shape[0],):
            raise ValueError(f"prune needs a bool mask [{self.coords.shape[0]}]")
        return SparseTensor(
            self.coords[keep], self.feats[keep], self.res, self.batch_size, check=False
        )

    def to(self, *args: Any, **kwargs: Any) -> SparseTensor:
        """Move/cast like ``Tensor.to``: feats take dtype and device, coords only the device.

        Moving to another device gives a fresh cache (cached maps are device tensors)."""
        feats = self.feats.to(*args, **kwargs)
        if feats.device == self.coords.device:
            return self.replace(feats)
        coords = self.coords.to(feats.device)
        return SparseTensor(coords, feats, self.res, self.batch_size, check=False)

    # ------------------------------------------------------------------ layout
    @property
    def device(self) -> torch.device:
        return self.feats.device

    @property
    def dtype(self) -> torch.dtype:
        return self.feats.dtype

    @property
    def num_voxels(self) -> int:
        return int(self.coords.shape[0])

    @property
    def num_channels(self) -> int:
        return int(self.feats.shape[1])

    def cached(self, key: Hashable, build: Callable[[], Any]) -> Any:
        """``cache[key]``, computed by ``build()`` on first use."""
        if key not in self.cache:
            self.cache[key] = build()
        return self.cache[key]

    @property
    def batch_counts(self) -> Tensor:
        """Rows per sample, int64 ``[batch_size]``."""
        return self.cached(
            ("counts",),
            lambda: torch.bincount(self.coords[:, 0].long(), minlength=self.batch_size),
        )

    @property
    def layout(self) -> Tensor:
        """Row offsets ``[batch_size+1]``: sample b owns rows ``layout[b]:layout[b+1]``."""
        return self.cached(("layout",), lambda: _offsets(self.batch_counts))

    def keys(self, margin: int = 0) -> Tensor:
        return self.cached(("keys", margin), lambda: voxel_keys(self.coords, self.res, margin))

    def to_dense(self) -> Tensor:
        """Dense ``[B, C, res, res, res]`` grid, zeros at inactive voxels (tests, debugging)."""
        out = self.feats.new_zeros(self.batch_size, self.res, self.res, self.res, self.num_channels)
        c = self.coords.long()
        out[c[:, 0], c[:, 1], c[:, 2], c[:, 3]] = self.feats
        return out.permute(0, 4, 1, 2, 3).contiguous()

    def __repr__(self) -> str:
        return (
            f"SparseTensor(n={self.num_voxels}, C={self.num_channels}, res={self.res}, "
            f"batch_size={self.batch_size}, dtype={self.dtype}, device={self.device})"
        )


def _offsets(counts: Tensor) -> Tensor:
    return torch.cat([counts.new_zeros(1), torch.cumsum(counts, 0)])
