"""The T-VAE latent as a function of the connectivity: what the sketch parametrisation predicts.

With the offset sketch, the T-VAE's posterior mean is, up to a small learned part, a linear
map of the neighbour indicator over each vertex's K nearest candidates (`OffsetSketch.basis`):
``z_i = sum_k y_ik B_ik``, with ``B`` from positions alone. On the default models, decoding
that sketch part alone scores about the same val edge F1 as the full mean
(docs/experiments.md). So a flow can predict ``y`` (one logit per candidate pair, as the T-VAE's
edge head does) and reach every latent that the decoder was trained on, instead of regressing
48 free numbers per vertex.

`LatentBasis` carries ``B`` already in the flow's normalised units, ``(z - mean) / std``, so
the model needs no latent statistics: ``z_n = sum_k y_k atoms_k - shift``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from lato2.config.tflow import TFlowConfig
from lato2.tflow.pair_geometry import PairFeatures, pair_features
from lato2.tvae.batch import TopoBatch
from lato2.tvae.model import TVAE


@dataclass(frozen=True)
class LatentBasis:
    atoms: Tensor  # [B,N,K,L] normalised units (0 where ok is False)
    shift: Tensor  # [L] mean / std
    nbr: Tensor  # [B,N,K] each vertex's K nearest other vertices
    ok: Tensor  # [B,N,K] bool: a real candidate of a real vertex
    feats: Tensor  # [B,N,K,F] position-only pair features (`pair_features`)

    def latent(self, y: Tensor) -> Tensor:
        """``[B,N,L]`` normalised latent of candidate weights ``y [B,N,K]``."""
        return torch.einsum("bnk,bnkl->bnl", y.to(self.atoms.dtype), self.atoms) - self.shift

    @torch.no_grad()
    def readout(self, z_t: Tensor, t: Tensor, ridge: float = 1e-3) -> Tensor:
        """``[B,N,K]``: each candidate's weight in ``z_t [B,N,L]`` at times ``t [B]``, by a
        ridge least-squares fit of each vertex's atoms.

        Along the path ``z_t = (1 - t)(sum_k y_k atoms_k - shift) + t eps``, so
        ``z_t + (1 - t) shift = (1 - t) A y + t eps`` and the fit returns ``(1 - t) y`` plus
        the noise's projection: at t = 0 the true neighbours exactly (K <= L atoms of full
        rank). A pair head that reads this sees the sample's current choices, which a
        per-token projection of ``z_t`` only reaches after the network has learnt each
        vertex's frame-dependent atoms (without the readout, the decision from z_t near
        t = 0 was no better than from pure noise: docs/experiments.md)."""
        a = self.atoms.float()  # [B,N,K,L]
        rhs = z_t.float() + (1 - t.float())[:, None, None] * self.shift.float()
        gram = a @ a.transpose(-1, -2)  # [B,N,K,K]
        lam = ridge * gram.diagonal(dim1=-2, dim2=-1).mean(-1).clamp_min(1e-6)
        eye = torch.eye(a.shape[2], device=a.device, dtype=a.dtype)
        gram = gram + lam[..., None, None] * eye  # a padded slot (zero atom) solves to 0
        c = torch.linalg.solve(gram, (a @ rhs[..., None]))[..., 0]
        return c * self.ok

    def to(self, device: torch.device | str) -> LatentBasis:
        return LatentBasis(*(t.to(device) for t in self.__dict__.values()))


def latent_basis(
    tvae: TVAE,
    coords: Tensor,
    valid: Tensor,
    mean: np.ndarray,
    std: np.ndarray,
    k: int | None = None,
    features: PairFeatures = "basic",
) -> LatentBasis:
    """The basis of a padded batch ``coords [B,N,3]`` (``valid [B,N]``) under the T-VAE's
    offset sketch, normalised by the latent stats ``mean``, ``std`` ``[L]``, restricted to
    each vertex's ``k`` nearest candidates (None: all ``sketch_solve_k``). The solve still
    uses every atom, so the latent of a connectivity within them is exactly the T-VAE's;
    neighbours farther out are left to the decoder's edge MLP. ``features``: which pair
    features (`pair_features`). `basis_args` gives ``k`` and ``features`` of a flow config."""
    sketch = tvae.sketch
    if sketch is None:
        raise ValueError("tflow.parametrisation 'sketch' needs a T-VAE with offset_sketch: true")
    device = next(tvae.parameters()).device
    empty = torch.zeros(0, 3, dtype=torch.long, device=device)
    frame = tvae.sketch_frame(TopoBatch(coords.to(device), valid.to(device), empty))
    raw = sketch.basis(frame)
    m = torch.as_tensor(np.asarray(mean), dtype=raw.dtype, device=device)
    s = torch.as_tensor(np.asarray(std), dtype=raw.dtype, device=device)
    kk = raw.shape[2] if k is None else min(k, raw.shape[2])
    nbr, ok = frame.nbr[..., :kk], (frame.nbr_ok & valid.to(device)[..., None])[..., :kk]
    feats = pair_features(frame.x, nbr, ok, frame.scale[:, None] * frame.local, features=features)
    return LatentBasis(raw[:, :, :kk] / s * ok[..., None], m / s, nbr, ok, feats)


def basis_args(config: TFlowConfig) -> dict[str, Any]:
    """The keyword arguments of `latent_basis` that a flow's config fixes (its pair head's
    candidates and features), so training and sampling build the same basis."""
    return {"k": config.pair_k, "features": config.pair_features}


def pad_bases(bases: Sequence[LatentBasis], n: int) -> LatentBasis:
    """One batch of per-mesh bases (each ``B = 1``), padded to ``n`` vertices and to the
    largest K (a mesh with fewer than K+1 vertices has fewer candidates)."""
    k = max(b.nbr.shape[2] for b in bases)
    out = []
    for b in bases:
        pad_n, pad_k = n - b.nbr.shape[1], k - b.nbr.shape[2]
        out.append(
            LatentBasis(
                F.pad(b.atoms, (0, 0, 0, pad_k, 0, pad_n)),
                b.shift,
                F.pad(b.nbr, (0, pad_k, 0, pad_n)),
                F.pad(b.ok, (0, pad_k, 0, pad_n)),
                F.pad(b.feats, (0, 0, 0, pad_k, 0, pad_n)),
            )
        )
    cat = [torch.cat([getattr(b, f) for b in out]) for f in ("atoms", "nbr", "ok", "feats")]
    return LatentBasis(cat[0], bases[0].shift, cat[1], cat[2], cat[3])


def neighbour_labels(nbr: Tensor, ok: Tensor, edges: Sequence[np.ndarray]) -> Tensor:
    """``[B,N,K]`` float: 1 where candidate ``nbr[b,i,k]`` is a true neighbour of ``i`` in
    mesh ``b``'s ``edges [E,2]``."""
    b, n, _ = nbr.shape
    out = torch.zeros(nbr.shape, dtype=torch.float32)
    rows = torch.arange(n)[:, None].expand_as(nbr[0])
    for m, e in enumerate(edges):
        e = torch.as_tensor(np.asarray(e, np.int64).reshape(-1, 2))
        keys = torch.cat([e[:, 0] * n + e[:, 1], e[:, 1] * n + e[:, 0]])
        out[m] = torch.isin(rows * n + nbr[m].cpu(), keys).float()
    return out * ok.cpu()
