"""Ground-truth vertex voxels of a batch, queried at any level of the decoder.

A voxel at resolution ``res`` is positive when it contains a clustered vertex, i.e. when it
is an ancestor of one of the fine cells ``fine_coords``. Membership is a ``searchsorted`` over
sorted int64 voxel keys (one sorted key array per level, cached).
"""

from __future__ import annotations

import torch
from torch import Tensor

from lato2.sparse.tensor import find_keys, voxel_keys


class VertexTargets:
    """``fine_coords`` [V,3] (int) of each sample ``batch`` [V], their sub-voxel ``offsets``
    [V,3] (half-voxel units), on the ``fine_res`` grid."""

    def __init__(self, fine_coords: Tensor, batch: Tensor, offsets: Tensor, fine_res: int) -> None:
        if fine_coords.ndim != 2 or fine_coords.shape[1] != 3:
            raise ValueError(f"fine_coords must be [V,3], got {tuple(fine_coords.shape)}")
        if batch.shape != fine_coords.shape[:1] or offsets.shape != fine_coords.shape:
            raise ValueError("fine_coords, batch and offsets must have one row per vertex")
        if fine_coords.numel() and (
            bool((fine_coords < 0).any()) or bool((fine_coords >= fine_res).any())
        ):
            raise ValueError(f"fine_coords outside [0, {fine_res}): wrong grid.fine_res?")
        self.coords = torch.cat([batch[:, None].long(), fine_coords.long()], dim=1)
        self.offsets = offsets
        self.fine_res = fine_res
        self._keys: dict[int, tuple[Tensor, Tensor]] = {}

    def _sorted(self, res: int) -> tuple[Tensor, Tensor]:
        """Sorted unique keys of the ancestors at ``res``, and for the fine grid the vertex
        row of each key."""
        if res not in self._keys:
            shift = self.fine_res // res
            if shift * res != self.fine_res:
                raise ValueError(f"res {res} does not divide fine_res {self.fine_res}")
            c = torch.cat([self.coords[:, :1], self.coords[:, 1:] // shift], dim=1)
            keys, rows = torch.sort(voxel_keys(c, res))
            first = torch.ones_like(keys, dtype=torch.bool)
            first[1:] = keys[1:] != keys[:-1]
            self._keys[res] = (keys[first], rows[first])
        return self._keys[res]

    def _find(self, coords: Tensor, res: int) -> tuple[Tensor, Tensor]:
        keys, rows = self._sorted(res)
        pos, hit = find_keys(keys, voxel_keys(coords, res))
        if keys.numel() == 0:
            return hit, pos  # nothing found; no rows to gather from
        return hit, rows[pos]

    def labels(self, coords: Tensor, res: int) -> Tensor:
        """Bool [N]: does voxel ``coords`` [N,4] (batch,x,y,z at ``res``) hold a vertex?"""
        return self._find(coords, res)[0]

    def fine_offsets(self, coords: Tensor) -> tuple[Tensor, Tensor]:
        """Target offsets [N,3] of fine voxels ``coords`` and the bool mask of those that hold
        a vertex (elsewhere the target is meaningless)."""
        hit, rows = self._find(coords, self.fine_res)
        return self.offsets[rows], hit
