"""Position-only features of each vertex's candidate pairs, for the sketch parametrisation.

Which of a vertex's nearest candidates it connects to is mostly a question of local geometry,
which a small transformer learns slowly from absolute positions: at CPU scale a first
sketch-parametrised T-Flow with only the states ``h_i, h_j`` and positions in its pair head
stayed at the prior's BCE for 100 steps (docs/experiments.md). These features hand it the
classical cues directly, per candidate ``j`` (the k-th nearest of ``i``):
- the offset ``(x_j - x_i)`` and its length in units of i's local spacing;
- the rank ``k / K``;
- the Gabriel test: how many of i's other candidates lie inside the sphere with diameter
  ``ij`` (0 for a Gabriel edge; any point inside it is nearer to i than j is, so it is
  among i's earlier candidates and the count is exact), as ``log1p``, and the smallest
  distance of one of them to the sphere's centre, over its radius.
With ``features="extended"`` (``tflow.pair_features: extended``), seven more cues that learned meshing
methods use and that a 500-step CPU model does not find alone:
- mutual nearness: whether i is among j's own candidates, and at which rank (mesh edges are
  mostly mutual near neighbours; a pair across a thin part is often one-sided);
- shared neighbours: the share of i's candidates that are also j's;
- the local surface: each vertex's normal from a PCA of its ``NORMAL_K`` nearest, and
  ``|n_i . d|``, ``|n_j . d|`` (d the unit offset: an edge lies in the tangent plane),
  ``|n_i . n_j|`` and i's planarity (smallest PCA eigenvalue over their sum).
All come from the binned positions that the T-VAE sees, without gradients.
"""

from __future__ import annotations

from typing import Literal

import torch
from torch import Tensor

PairFeatures = Literal["basic", "extended"]  # the values of tflow.pair_features

NUM_PAIR_FEATURES = 7
NUM_EXTENDED_FEATURES = 14
NORMAL_K = 8


def num_pair_features(features: PairFeatures) -> int:
    return NUM_EXTENDED_FEATURES if features == "extended" else NUM_PAIR_FEATURES


@torch.no_grad()
def pair_features(
    x: Tensor,
    nbr: Tensor,
    ok: Tensor,
    spacing: Tensor,
    chunk: int = 1024,
    features: PairFeatures = "basic",
) -> Tensor:
    """``[B,N,K,F]`` (F = `num_pair_features`) for positions ``x [B,N,3]``, candidates
    ``nbr [B,N,K]`` (``ok`` marks real ones) and each vertex's spacing ``[B,N]`` (absolute
    units)."""
    b, n, k = nbr.shape
    out = x.new_zeros(b, n, k, num_pair_features(features))
    surface = local_normals(x, nbr, ok) if features == "extended" else None
    rank = torch.arange(k, device=x.device, dtype=x.dtype) / max(k, 1)
    for r0 in range(0, n, chunk):
        r1 = min(n, r0 + chunk)
        nb = nbr[:, r0:r1]
        cand = torch.gather(x, 1, nb.reshape(b, -1, 1).expand(-1, -1, 3)).reshape(*nb.shape, 3)
        off = cand - x[:, r0:r1, None]  # [B,R,K,3]
        off = off / spacing[:, r0:r1, None, None].clamp_min(1e-9)
        length = off.norm(dim=-1)  # [B,R,K]
        mid, radius = 0.5 * off, 0.5 * length
        d = torch.cdist(mid.reshape(-1, k, 3), off.reshape(-1, k, 3)).reshape(b, r1 - r0, k, k)
        d = d.masked_fill(~ok[:, r0:r1, None, :], float("inf"))  # padding candidates
        d.diagonal(dim1=-2, dim2=-1).fill_(float("inf"))  # not j itself
        ratio = d / radius[..., None].clamp_min(1e-9)
        inside = (ratio < 1.0).sum(-1).to(x.dtype)
        nearest = ratio.min(-1).values.clamp(max=4.0)
        out[:, r0:r1, :, :NUM_PAIR_FEATURES] = torch.cat(
            [off, length[..., None], rank.expand_as(length)[..., None],
             inside.log1p()[..., None], nearest[..., None]],
            dim=-1,
        )  # fmt: skip
        if surface is not None:
            unit = off / length[..., None].clamp_min(1e-9)
            out[:, r0:r1, :, NUM_PAIR_FEATURES:] = _extended(nbr, ok, r0, r1, unit, *surface)
    return out * ok[..., None]


def _extended(
    nbr: Tensor, ok: Tensor, r0: int, r1: int, unit: Tensor, normal: Tensor, planarity: Tensor
) -> Tensor:
    """The seven extended features of rows ``r0:r1`` (``unit [B,R,K,3]``: unit offsets)."""
    b, n, k = nbr.shape
    flat = (nbr[:, r0:r1] + n * torch.arange(b, device=nbr.device)[:, None, None]).reshape(-1)
    theirs = nbr.reshape(b * n, k).index_select(0, flat).reshape(b, r1 - r0, k, k)
    theirs_ok = ok.reshape(b * n, k).index_select(0, flat).reshape(b, r1 - r0, k, k)
    me = torch.arange(r0, r1, device=nbr.device)[None, :, None, None]
    hit = (theirs == me) & theirs_ok  # [B,R,K,K]: i is j's candidate at that slot
    mutual = hit.any(-1)
    slot = torch.where(mutual, hit.float().argmax(-1), torch.full_like(mutual, k, dtype=torch.long))
    mine = nbr[:, r0:r1].masked_fill(~ok[:, r0:r1], -1)[:, :, None, :, None]  # [B,R,1,K,1]
    shared = ((theirs.masked_fill(~theirs_ok, -2)[:, :, :, None, :] == mine).any(-1)).sum(-1)
    n_i = normal[:, r0:r1, None].expand_as(unit)
    n_j = normal.reshape(b * n, 3).index_select(0, flat).reshape(b, r1 - r0, k, 3)
    dots = [(unit * n_i).sum(-1).abs(), (unit * n_j).sum(-1).abs(), (n_i * n_j).sum(-1).abs()]
    return torch.stack(
        [mutual.to(unit.dtype), slot.to(unit.dtype) / k, shared.to(unit.dtype) / k, *dots,
         planarity[:, r0:r1, None].expand(-1, -1, k)],
        dim=-1,
    )  # fmt: skip


def local_normals(x: Tensor, nbr: Tensor, ok: Tensor) -> tuple[Tensor, Tensor]:
    """Unit normals ``[B,N,3]`` (sign arbitrary) and planarity ``[B,N]`` from a PCA of each
    vertex with its ``NORMAL_K`` nearest candidates (real ones only)."""
    b, n, k = nbr.shape
    m = min(NORMAL_K, k)
    idx = nbr[..., :m].reshape(b, -1, 1).expand(-1, -1, 3)
    pts = torch.cat([x[:, :, None], torch.gather(x, 1, idx).reshape(b, n, m, 3)], 2)
    w = torch.cat([torch.ones_like(ok[..., :1]), ok[..., :m]], -1).to(x.dtype)[..., None]
    centre = (pts * w).sum(2) / w.sum(2)
    d = (pts - centre[:, :, None]) * w
    cov = d.transpose(-1, -2) @ d / w.sum(2)[..., None]  # [B,N,3,3]
    cov = cov.double() + 1e-12 * torch.eye(3, dtype=torch.float64, device=x.device)
    evals, evecs = torch.linalg.eigh(cov)
    planarity = evals[..., 0] / evals.sum(-1).clamp_min(1e-30)
    return evecs[..., 0].to(x.dtype), planarity.to(x.dtype)
