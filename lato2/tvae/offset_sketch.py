"""Neighbour-offset sketch: a per-vertex latent that a pair test can read directly.

Not in the paper; the CPU-scale T-VAE's answer to slow learning. The same lesson as the
V-VAE's `VertexPool`: a small model reaches the latent only through a long chain of
attention blocks and LayerNorms, so at first it learns the connectivity very slowly.

Encoder side: ``s_i = P sum_{j in N(i)} phi((x_j - x_i) / r)``, a sum through the encoder's
adjacency mask (`AttnMask.masked_sum`), so the edges still enter only through the mask. It
adds to the posterior mean.
``phi(d) = [cos(W d), sin(W d)] / sqrt(F)`` are random Fourier features of the offset, and
``W`` [F,3] and ``P`` [L,2F] are learned. ``r`` is the mesh's typical vertex spacing (the
median over vertices of the mean distance to the ``k`` nearest), so one ``W`` serves coarse
and dense meshes. It comes from positions only, which the decoder has too.

Decoder side, the matched filter: ``g env_ij (<z_i, P phi(d_ij)> + <z_j, P phi(d_ji)>)``,
with a learned Gaussian envelope over ``|x_i - x_j| / r`` (`SketchReadout`). For a
sketch latent this is, per end, ``sum_k K(d_ij, d_ik)`` over i's true neighbours k. The kernel
``K = phi^T P^T P phi`` peaks where the offsets agree, so the test works before any training.
With a per-mesh ``r``, ``cos(w.(x_j - x_i)/r)`` splits into per-vertex factors
(``cos a cos b + sin a sin b``, as in RoPE). So the term is a bilinear form
``<left_i, right_j> + <left_j, right_i>``, times the envelope: two GEMMs and a distance per
block of all-pairs decoding.

So a random ``W`` and ``P`` already separate a mesh's true edges from its near candidates,
and training learns ``P`` and ``W`` from there (the figures, by rank of ``P``, are in
docs/experiments.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from lato2.nn.masks import AttnMask


@dataclass(frozen=True)
class SketchFrame:
    """What both ends of the sketch derive from the (binned) positions alone."""

    x: Tensor  # [B,N,3] binned cell centres in [-0.5, 0.5]
    scale: Tensor  # [B] the mesh's vertex spacing r
    local: Tensor  # [B,N] each vertex's spacing in units of r
    nbr: Tensor  # [B,N,K] the K nearest other vertices (padding is never one)
    nbr_ok: Tensor  # [B,N,K] False where a mesh has fewer than K+1 vertices


# neighbours whose mean distance is a vertex's spacing (the mesh's r is their median)
SPACING_K = 4


@torch.no_grad()
def sketch_frame(x: Tensor, valid: Tensor, k_scale: int, k_atoms: int, chunk: int = 2048):
    """The `SketchFrame` of coords ``x [B,N,3]``: the ``max(k_scale, k_atoms)`` nearest
    neighbours of every vertex, by brute force in row chunks (memory ``chunk x N``).

    A vertex's spacing is the mean distance to its ``k_scale`` nearest; the mesh's ``r`` is
    the median of those. A mesh with fewer than 2 vertices, and padding, get 1. Duplicated
    vertices give zero distances, so both scales are floored (1e-6, and 1e-3 of ``r``) and
    never divide by zero.
    """
    b, n, _ = x.shape
    k = max(1, min(max(k_scale, k_atoms), n - 1))
    idx = torch.zeros(b, n, k, dtype=torch.long, device=x.device)
    dist = torch.full((b, n, k), float("inf"), device=x.device)
    for r0 in range(0, n, chunk):
        r1 = min(n, r0 + chunk)
        d = torch.cdist(x[:, r0:r1].float(), x.float())  # [B,R,N]
        d.masked_fill_(~valid[:, None, :], float("inf"))
        rows = torch.arange(r0, r1, device=x.device)
        d[:, rows - r0, rows] = float("inf")  # never oneself, even at a duplicate position
        dist[:, r0:r1], idx[:, r0:r1] = d.topk(k, dim=2, largest=False)
    ok = torch.isfinite(dist) & valid[:, :, None]
    scale, local = x.new_ones(b), x.new_ones(b, n)
    ks = min(k_scale, k)
    for i in range(b):
        okv = ok[i, :, :ks].all(1) & valid[i]
        if not okv.any():
            continue
        m = dist[i, okv, :ks].mean(1)
        scale[i] = m.median().clamp_min(1e-6)
        local[i, okv] = (m / scale[i]).clamp_min(1e-3)
    kk = min(k_atoms, k)
    return SketchFrame(x, scale, local, idx[..., :kk], ok[..., :kk])


class OffsetSketch(nn.Module):
    def __init__(
        self,
        latent_dim: int,
        features: int = 64,
        sigma: float = 4.0,
        radius: float = 3.0,
        ridge: float = 0.05,
    ) -> None:
        super().__init__()
        self.features, self.ridge = features, ridge
        self.freqs = nn.Parameter(torch.randn(features, 3) * sigma)  # W: radians per spacing
        # P: E|P phi|^2 = |phi|^2 = 1, so a true neighbour reads about 1 at each end
        self.proj = nn.Parameter(torch.randn(latent_dim, 2 * features) / math.sqrt(latent_dim))
        self.gain = nn.Parameter(torch.tensor(2.0))  # g: logit units per matched neighbour
        self.log_radius = nn.Parameter(torch.tensor(math.log(radius)))  # rho, in spacings

    def _phases(self, f: SketchFrame) -> Tensor:
        """``W x / r`` ``[B,N,F]``. Always float32: phases reach hundreds of radians, which
        bf16 autocast would garble."""
        with torch.autocast(f.x.device.type, enabled=False):
            return (f.x.float() / f.scale[:, None, None].float()) @ self.freqs.float().T

    def _codes(self, ang: Tensor) -> Tensor:
        """``P phi`` for offset phases ``ang [..., F]`` (no ``[..., 2F]`` copy is made)."""
        pc, ps = (self.proj.float() / math.sqrt(self.features)).chunk(2, dim=1)
        return ang.cos() @ pc.T + ang.sin() @ ps.T

    def encode(self, f: SketchFrame, mask: AttnMask, chunk: int = 4096) -> Tensor:
        """The latent sketch ``[B,N,L]``, the neighbours read through the encoder's own mask.

        The sum over ``j`` runs as a masked sum of per-vertex ``[cos Wx_j/r, sin Wx_j/r]``.
        Rotating by ``-W x_i / r`` makes each term relative, and then the self term
        ``phi(0)`` is removed (the diagonal is always allowed). So the edges enter only
        through the mask. With neighbour atoms in the frame, the sum is then whitened
        (`_solve`)."""
        with torch.autocast(f.x.device.type, enabled=False):
            a = self._phases(f)
            c, s = a.cos(), a.sin()
            sc, ss = mask.masked_sum(torch.cat([c, s], -1), chunk).chunk(2, dim=-1)
            rel_c = sc * c + ss * s - 1.0  # sum_j cos(W(x_j - x_i)/r), self (cos 0 = 1) out
            rel_s = ss * c - sc * s  # sum_j sin(W(x_j - x_i)/r); the self term is 0
            phi = torch.cat([rel_c, rel_s], -1) / math.sqrt(self.features)
            sketch = phi @ self.proj.float().T
            return self._solve(sketch, a, f) if f.nbr.shape[-1] else sketch

    def _solve(self, sketch: Tensor, a: Tensor, f: SketchFrame, chunk: int = 1024) -> Tensor:
        """Least-squares codes ``z_i = (A_i A_i^T + lam I)^-1 s_i``.

        ``A_i`` holds the codes ``P phi(d_ij)`` of i's K nearest vertices, the candidates
        that kNN decoding will score, and ``s_i = A_i y_i`` for the true-neighbour
        indicator ``y_i``. The readout ``A_i^T z_i`` is then the ridge projection of
        ``y_i`` onto what ``L`` numbers can hold, not ``y_i`` plus cross-talk from every
        correlated candidate. ``lam`` is ``ridge`` times the mean eigenvalue. That is why the
        whitened code decodes better than the plain sum even with a random ``P``, before any
        training (docs/experiments.md).
        """
        out = []
        for r0 in range(0, a.shape[1], chunk):
            _, gram = self._atoms(a, f, r0, r0 + chunk)
            out.append(torch.linalg.solve(gram, sketch[:, r0 : r0 + chunk, :, None])[..., 0])
        return torch.cat(out, 1)

    @torch.no_grad()
    def _atoms(self, a: Tensor, f: SketchFrame, r0: int, r1: int) -> tuple[Tensor, Tensor]:
        """Rows ``r0:r1``: the candidates' codes ``[B,R,K,L]`` (0 where ``nbr_ok`` is False)
        and the ridged Gram ``A A^T + lam I`` ``[B,R,L,L]``. Not trained through: the
        preconditioner's gradient would double the step time."""
        nb, ok = f.nbr[:, r0:r1], f.nbr_ok[:, r0:r1]
        b = a.shape[0]
        rows = torch.gather(a, 1, nb.reshape(b, -1, 1).expand(-1, -1, a.shape[-1]))
        atoms = self._codes(rows.reshape(*nb.shape, -1) - a[:, r0:r1, None])
        if not bool(ok.all()):  # a mesh with fewer than K+1 vertices
            atoms = atoms * ok[..., None]
        gram = atoms.transpose(-1, -2) @ atoms
        lam = self.ridge * gram.diagonal(dim1=-2, dim2=-1).mean(-1).clamp_min(1e-6)
        gram += lam[..., None, None] * torch.eye(gram.shape[-1], device=a.device)
        return atoms, gram

    @torch.no_grad()
    def basis(self, f: SketchFrame, chunk: int = 1024) -> Tensor:
        """``[B,N,K,L]``: the latent as a linear map of the neighbour indicator over the
        frame's K candidates, ``z_i = sum_k y_ik basis[i,k]`` (`_solve` of ``s_i = A_i y_i``).

        It comes from positions alone. The T-Flow's sketch parametrisation predicts ``y`` and
        maps it through this basis, so a flow sample is a latent the decoder has seen. It
        drops true neighbours beyond the K nearest, which the encoder's mask sum keeps."""
        if not f.nbr.shape[-1]:
            raise ValueError("the sketch frame has no candidate atoms (sketch_solve_k is 0)")
        with torch.autocast(f.x.device.type, enabled=False):
            a = self._phases(f)
            out = []
            for r0 in range(0, a.shape[1], chunk):
                atoms, gram = self._atoms(a, f, r0, r0 + chunk)
                out.append(torch.linalg.solve(gram, atoms.transpose(-1, -2)).transpose(-1, -2))
            return torch.cat(out, 1)

    def readout(self, z: Tensor, f: SketchFrame) -> SketchReadout:
        """The matched filter for latents ``z [B,N,L]`` (see `SketchReadout`)."""
        a = self._phases(f)
        c, s = a.cos(), a.sin()
        u = (z.float() @ self.proj) * (self.gain / math.sqrt(self.features))
        uc, us = u.chunk(2, dim=-1)
        left = torch.cat([uc * c - us * s, uc * s + us * c], -1)
        flat = [t.reshape(-1, t.shape[-1]) for t in (left, torch.cat([c, s], -1))]
        pos = (f.x.float() / f.scale[:, None, None]).reshape(-1, 3)
        return SketchReadout(flat[0], flat[1], pos, f.local.reshape(-1), self.log_radius.exp())

    def pair_term(self, z: Tensor, f: SketchFrame, pairs: Tensor) -> Tensor:
        """The readout per pair ``[M,3]`` (batch, i, j) without the factorisation: the tests'
        reference."""
        b, i, j = pairs.unbind(1)
        x, r = f.x, f.scale[b, None]

        def read(a: Tensor, c: Tensor) -> Tensor:
            return (z[b, a] * self._codes(((x[b, c] - x[b, a]) / r) @ self.freqs.T)).sum(-1)

        d2 = (((x[b, i] - x[b, j]) / r) ** 2).sum(-1) / (f.local[b, i] * f.local[b, j])
        env = torch.exp(-0.5 * d2 / self.log_radius.exp() ** 2)
        return self.gain * env * (read(i, j) + read(j, i))


@dataclass(frozen=True)
class SketchReadout:
    """``env_ij (<left_i, right_j> + <left_j, right_i>)`` over flat vertex rows (``b*N + i``).

    ``<left_i, right_j> = g <z_i, P phi(d_ij)>``. The envelope
    ``env = exp(-|x_i - x_j|^2 / (2 rho^2 r^2 l_i l_j))``, with ``l`` each vertex's spacing
    relative to the mesh's, confines the term to pairs a few *local* spacings apart.
    Further out, a rank-``L`` kernel reads only cross-talk, and kNN decoding with K = 64
    turned it into false positives: without an envelope, unseen real meshes scored a far
    lower edge F1 at K = 64 than at K = 16 (docs/experiments.md, "T-VAE: what moved it").
    Farther pairs are left to the edge MLP. The term is exactly symmetric.
    """

    left: Tensor  # [T,2F]
    right: Tensor  # [T,2F]
    pos: Tensor  # [T,3] coordinates in units of the mesh's spacing
    local: Tensor  # [T] each vertex's spacing in units of the mesh's
    radius: Tensor  # rho, in spacings

    def pairs(self, a: Tensor, b: Tensor) -> Tensor:
        """``[M]`` for flat row indices ``a``, ``b``."""
        la, ra, pa, sa = (
            t.index_select(0, a) for t in (self.left, self.right, self.pos, self.local)
        )
        lb, rb, pb, sb = (
            t.index_select(0, b) for t in (self.left, self.right, self.pos, self.local)
        )
        dot = (la * rb).sum(-1) + (lb * ra).sum(-1)
        d2 = ((pa - pb) ** 2).sum(-1) / (sa * sb)
        return dot * self._envelope(d2)

    def block(self, r0: int, r1: int, c0: int, c1: int) -> Tensor:
        """``[R,C]`` for rows ``r0:r1`` against columns ``c0:c1``: two GEMMs."""
        lr, rr, lc, rc = self.left[r0:r1], self.right[r0:r1], self.left[c0:c1], self.right[c0:c1]
        d2 = torch.cdist(self.pos[r0:r1], self.pos[c0:c1]).square()
        d2 /= self.local[r0:r1, None] * self.local[None, c0:c1]
        return (lr @ rc.T + rr @ lc.T) * self._envelope(d2)

    def mesh(self, b: int, n: int) -> SketchReadout:
        """Mesh ``b``'s rows of a batch padded to ``n`` vertices (decoding takes one mesh)."""
        rows = slice(b * n, (b + 1) * n)
        return SketchReadout(
            self.left[rows], self.right[rows], self.pos[rows], self.local[rows], self.radius
        )

    def _envelope(self, d2: Tensor) -> Tensor:
        return torch.exp(-0.5 * d2 / self.radius**2)
