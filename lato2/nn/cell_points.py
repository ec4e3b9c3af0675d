"""Per cell of a sparse grid, a learned summary of the surface points that fall inside it.

A latent (or decoder) cell knows *that* the surface passes through it, not *where*; the
cell's own points say where. `CellPoints` embeds each point by its offset to its cell centre
(in half-cell units) and its normal, mean-pools the embeddings per cell and projects them to
the feature width; a cell with no point gets 0. Mean pooling makes the feature independent
of the point order. The V-Flow reads it on S (``vflow.cond_local``) and the V-VAE's decoder
at every level (``vvae.decoder_points``), so one implementation serves both.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lato2.grid import voxelize_tensor
from lato2.sparse import SparseTensor
from lato2.sparse.tensor import find_keys, voxel_keys


@dataclass(frozen=True)
class CellCloud:
    """Surface points of a batch, flat: ``points [P,3]`` in [-0.5, 0.5], ``normals [P,3]``
    (or None) and ``batch [P]``, the sample each point belongs to."""

    points: Tensor
    normals: Tensor | None
    batch: Tensor

    @staticmethod
    def of_padded(points: Tensor, normals: Tensor | None, keep: Tensor | None = None) -> CellCloud:
        """From ``points [B,P,3]`` (+ ``normals``); samples with ``keep [B]`` False drop out."""
        b, p, _ = points.shape
        owner = torch.arange(b, device=points.device).repeat_interleave(p)
        rows = torch.ones_like(owner, dtype=torch.bool) if keep is None else keep[owner]
        nrm = None if normals is None else normals.reshape(-1, 3)[rows]
        return CellCloud(points.reshape(-1, 3)[rows], nrm, owner[rows])


class CellPoints(nn.Module):
    """``(x: SparseTensor, cloud: CellCloud) -> [N, out_dim]`` on the rows of ``x``."""

    def __init__(self, width: int, out_dim: int, normals: bool = True) -> None:
        super().__init__()
        self.normals = normals
        self.mlp1 = nn.Linear(6 if normals else 3, width)
        self.mlp2 = nn.Linear(width, width)
        self.proj = nn.Linear(width, out_dim)

    def forward(self, x: SparseTensor, cloud: CellCloud) -> Tensor:
        res = x.res
        pts = cloud.points
        ij = voxelize_tensor(pts, res)
        keys, order = torch.sort(voxel_keys(x.coords, res))
        q = torch.cat([cloud.batch[:, None].to(ij.dtype), ij], 1)
        pos, hit = find_keys(keys, voxel_keys(q, res))
        centre = (ij.to(pts.dtype) + 0.5) / res - 0.5
        feat = (pts - centre) * 2.0 * res
        if self.normals:
            if cloud.normals is None:
                raise ValueError("these cell features read normals: give the cloud's normals")
            feat = torch.cat([feat, cloud.normals.to(feat.dtype)], 1)
        h = self.mlp2(F.gelu(self.mlp1(feat)))
        rows = order.index_select(0, pos[hit])
        total = h.new_zeros(x.num_voxels, h.shape[1]).index_add(0, rows, h[hit])
        count = h.new_zeros(x.num_voxels).index_add(0, rows, h.new_ones(rows.shape[0]))
        return self.proj(F.gelu(total / count.clamp_min(1.0)[:, None])) * (count > 0)[:, None]
