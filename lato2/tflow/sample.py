"""Sampling a topology latent for a vertex set: the T-Flow's inference, one mesh at a time.

The noise comes from ``generator_for(seed, key)`` (key: the mesh id), so a mesh's sample
does not depend on which others are evaluated with it; the Euler sampler runs t from 1 to 0
and the result is denormalised with the train-split stats the flow was trained on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from lato2.data.latent_stats import STATS_FILE, LatentStats
from lato2.flow import generator_for, noise_like, sample
from lato2.flow.sampler import Inpaint
from lato2.sparse.pool import segment_reduce
from lato2.tflow.basis import LatentBasis, basis_args, latent_basis, neighbour_labels
from lato2.tflow.model import FlowOutput, TFlow
from lato2.tflow.occupancy import occupancy_grid, voxelize_vertices
from lato2.tvae.model import TVAE

__all__ = ["STATS_FILE", "LatentStats", "TopologySample", "sample_topology", "structure_of"]


@dataclass
class TopologySample:
    """A sampled topology latent and, for a sketch-parametrised flow, the last step's pair
    weights: ``pair_edges [P,2]`` (i < j, sorted, unique) over the candidate pairs, with
    ``pair_probs [P]`` the larger of the two directions' probabilities."""

    z: Tensor  # [N,L] denormalised T-VAE latent
    pair_edges: np.ndarray | None = None
    pair_probs: np.ndarray | None = None


@torch.no_grad()
def sample_topology(
    model: TFlow,
    stats: LatentStats,
    vertices: np.ndarray,
    occupancy: np.ndarray | None,
    steps: int,
    rescale: float,
    seed: int,
    key: str,
    tvae: TVAE | None = None,
    hold: tuple[np.ndarray, np.ndarray] | None = None,
) -> Tensor:
    """A T-VAE latent ``[N,L]`` (denormalised) for ``vertices [N,3]`` in [-0.5, 0.5], with
    the last step's pair weights for a sketch-parametrised flow (`TopologySample`).

    ``occupancy``: the structure's cells ``[C,3]`` at ``cg_res``; None uses the null token
    (no geometric context). `structure_of` gives the cells of the vertex set itself.
    ``tvae``: the decoder's T-VAE, whose offset-sketch basis a sketch-parametrised flow
    predicts through (required then, unused otherwise).

    ``hold``: ``(mask [N] bool, edges [E,2])`` for editing: the latents of the vertices in
    ``mask`` are those of the known connectivity ``edges`` (`known_latent`), held at every
    Euler step (`lato2.flow.sampler.Inpaint`) and returned exactly; only the others are
    sampled, seeing the held ones as context."""
    model.eval()
    device = next(model.parameters()).device
    n, dim = len(vertices), model.config.latent_dim
    coords = torch.as_tensor(np.asarray(vertices, np.float32), device=device)[None]
    valid = torch.ones(1, n, dtype=torch.bool, device=device)
    occ = drop = None
    if occupancy is not None:
        cells = torch.as_tensor(np.asarray(occupancy), dtype=torch.long)
        occ = occupancy_grid([cells], model.config.cg_res).to(device)
        drop = torch.zeros(1, dtype=torch.bool, device=device)
    noise = noise_like((1, n, dim), generator_for(seed, "tflow", key), device=device)
    basis = None
    if model.config.parametrisation == "sketch":
        if tvae is None:
            raise ValueError("a sketch-parametrised T-Flow samples through a T-VAE: pass tvae")
        basis = latent_basis(tvae, coords, valid, stats.mean, stats.std, **basis_args(model.config))
        basis = basis.to(device)

    inpaint = None
    if hold is not None:
        mask = torch.as_tensor(np.asarray(hold[0], bool), device=device).reshape(1, n)
        known = known_latent(tvae, stats, vertices, hold[1], basis).to(device)
        inpaint = Inpaint(known[None], mask)
    last: list[FlowOutput] = []

    def velocity(z: Tensor, t: Tensor) -> Tensor:
        out = model(z, t.reshape(1), coords, valid, occ, drop, basis, details=True)
        last[:] = [out]
        return out.v

    if model.config.objective == "regress":  # one pass, no noise: the deterministic baseline
        out = model(
            torch.zeros_like(noise), torch.ones(1, device=device), coords, valid, occ, drop, basis,
            details=True,
        )  # fmt: skip
        last[:] = [out]
        z = (out.v if out.z0 is None else out.z0)[0]
    else:
        z = sample(velocity, noise, steps, rescale, inpaint)[0]
    thr = model.config.sketch_threshold
    pairs: tuple[np.ndarray | None, np.ndarray | None] = (None, None)
    if basis is not None:
        logits = last[0].logits
        assert logits is not None
        w = torch.sigmoid(logits)
        pairs = _undirected(basis.nbr[0], basis.ok[0], w[0])
        if thr > 0:  # the last step's pair weights, made 0/1
            z = basis.latent(((w > thr) & basis.ok).float())[0]
    if inpaint is not None:  # the held entries exactly, whatever the last step did
        z = inpaint.apply(z[None], torch.zeros((), dtype=z.dtype), z[None])[0]
    mean = torch.as_tensor(stats.mean, dtype=z.dtype, device=device)
    std = torch.as_tensor(stats.std, dtype=z.dtype, device=device)
    return TopologySample(z * std + mean, *pairs)


def _undirected(nbr: Tensor, ok: Tensor, w: Tensor) -> tuple[np.ndarray, np.ndarray]:
    """Candidate pairs ``[P,2]`` (i < j, sorted) and the larger weight of their directions,
    from each vertex's candidates ``nbr [N,K]`` (``ok``: real) and weights ``w [N,K]``."""
    n, k = nbr.shape
    i = torch.arange(n, device=nbr.device)[:, None].expand(n, k)[ok]
    j, p = nbr[ok], w[ok].float()
    key = torch.minimum(i, j) * n + torch.maximum(i, j)
    uniq, inv = torch.unique(key, return_inverse=True)
    best = segment_reduce(p[:, None], inv, len(uniq), "max")[:, 0]
    u = uniq.cpu().numpy()
    return np.stack([u // n, u % n], 1), best.cpu().numpy()


@torch.no_grad()
def known_latent(
    tvae: TVAE | None,
    stats: LatentStats,
    vertices: np.ndarray,
    edges: np.ndarray,
    basis: LatentBasis | None = None,
) -> Tensor:
    """The normalised T-VAE latent ``[N,L]`` of a known connectivity ``edges [E,2]``.

    With a sketch ``basis`` it is the basis of the true neighbours, exactly what the flow was
    trained to reach (edges to vertices beyond the ``pair_k`` nearest are not in it); without
    one, the T-VAE encoder's posterior mean."""
    if basis is not None:
        return basis.latent(neighbour_labels(basis.nbr, basis.ok, [edges]).to(basis.atoms))[0]
    if tvae is None:
        raise ValueError("holding known latents needs the T-VAE (its encoder or its basis)")
    from lato2.tvae.batch import collate_meshes

    device = next(tvae.parameters()).device
    v = np.asarray(vertices, np.float32)
    mu = tvae.eval().encode(collate_meshes([(v, np.asarray(edges, np.int64))]).to(device))[0][0]
    mean = torch.as_tensor(stats.mean, dtype=mu.dtype, device=device)
    return (mu - mean) / torch.as_tensor(stats.std, dtype=mu.dtype, device=device)


def structure_of(vertices: np.ndarray, res: int) -> np.ndarray:
    """The coarse structure S of a bare vertex set: the cells at ``res`` that hold a vertex."""
    return voxelize_vertices(torch.as_tensor(np.asarray(vertices, np.float32)), res).numpy()
