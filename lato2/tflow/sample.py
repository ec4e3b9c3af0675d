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
) -> TopologySample:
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
    inputs = _inputs(model, stats, vertices, occupancy, tvae)
    n, dim = len(vertices), model.config.latent_dim
    device = inputs.coords.device
    noise = noise_like((1, n, dim), generator_for(seed, "tflow", key), device=device)
    inpaint = None
    if hold is not None:
        mask = torch.as_tensor(np.asarray(hold[0], bool), device=device).reshape(1, n)
        known = known_latent(tvae, stats, vertices, hold[1], inputs.basis).to(device)
        inpaint = Inpaint(known[None], mask)
    last: list[FlowOutput] = []

    def velocity(z: Tensor, t: Tensor) -> Tensor:
        guess = _guess(model, last[0]) if last else None
        last[:] = [inputs.run(model, z, t.reshape(1), guess)]
        return last[0].v

    if model.config.objective == "regress":  # one pass, no noise: the deterministic baseline
        last[:] = [inputs.run(model, torch.zeros_like(noise), torch.ones(1, device=device))]
        z = (last[0].v if last[0].z0 is None else last[0].z0)[0]
    else:
        z = sample(velocity, noise, steps, rescale, inpaint)[0]
    return _finish(model, stats, inputs.basis, last[0], z, inpaint)


@torch.no_grad()
def denoise_topology(
    model: TFlow,
    stats: LatentStats,
    vertices: np.ndarray,
    occupancy: np.ndarray | None,
    edges: np.ndarray,
    t: float,
    seed: int,
    key: str,
    tvae: TVAE | None = None,
) -> TopologySample:
    """One step from the true latent of ``edges`` noised to time ``t``, straight to t = 0:
    whether the flow reads ``z_t``. Near t = 0 the answer is in its input, so a flow that
    reads it decodes the truth; one that ignores ``z_t`` scores what it scores from noise."""
    inputs = _inputs(model, stats, vertices, occupancy, tvae)
    known = known_latent(tvae, stats, vertices, edges, inputs.basis).to(inputs.coords)
    gen = generator_for(seed, "tflow-probe", key)
    z_t = (1 - t) * known[None] + t * noise_like(known[None].shape, gen, device=known.device)
    out = inputs.run(model, z_t, torch.full((1,), float(t), device=known.device))
    z0 = out.z0 if out.z0 is not None else z_t - t * out.v  # z_t - t v = z on the path
    return _finish(model, stats, inputs.basis, out, z0[0], None)


@dataclass(frozen=True)
class _Inputs:
    """What every network call of one mesh's sampling shares."""

    coords: Tensor
    valid: Tensor
    occ: Tensor | None
    drop: Tensor | None
    basis: LatentBasis | None

    def run(self, model: TFlow, z: Tensor, t: Tensor, guess: Tensor | None = None) -> FlowOutput:
        args = (z, t, self.coords, self.valid, self.occ, self.drop, self.basis)
        out = model(*args, details=True, guess=guess)
        assert isinstance(out, FlowOutput)
        return out


def _guess(model: TFlow, last: FlowOutput) -> Tensor | None:
    """A self-conditioned flow's input at the next step: the last step's pair weights."""
    if not model.config.self_condition or last.logits is None:
        return None
    return torch.sigmoid(last.logits.float())


def _inputs(
    model: TFlow,
    stats: LatentStats,
    vertices: np.ndarray,
    occupancy: np.ndarray | None,
    tvae: TVAE | None,
) -> _Inputs:
    model.eval()
    device = next(model.parameters()).device
    coords = torch.as_tensor(np.asarray(vertices, np.float32), device=device)[None]
    valid = torch.ones(coords.shape[:2], dtype=torch.bool, device=device)
    occ = drop = None
    if occupancy is not None:
        cells = torch.as_tensor(np.asarray(occupancy), dtype=torch.long)
        occ = occupancy_grid([cells], model.config.cg_res).to(device)
        drop = torch.zeros(1, dtype=torch.bool, device=device)
    basis = None
    if model.config.parametrisation == "sketch":
        if tvae is None:
            raise ValueError("a sketch-parametrised T-Flow samples through a T-VAE: pass tvae")
        args = basis_args(model.config)
        basis = latent_basis(tvae, coords, valid, stats.mean, stats.std, **args)
        basis = basis.to(device)
    return _Inputs(coords, valid, occ, drop, basis)


def _finish(
    model: TFlow,
    stats: LatentStats,
    basis: LatentBasis | None,
    last: FlowOutput,
    z: Tensor,
    inpaint: Inpaint | None,
) -> TopologySample:
    """The sample of the last network output ``last`` and the Euler end ``z [N,L]``: for a
    sketch flow, the last step's pair weights thresholded at ``sketch_threshold``; held
    entries exactly; denormalised."""
    thr = model.config.sketch_threshold
    pairs: tuple[np.ndarray | None, np.ndarray | None] = (None, None)
    if basis is not None:
        logits = last.logits
        assert logits is not None
        w = torch.sigmoid(logits)
        pairs = _undirected(basis.nbr[0], basis.ok[0], w[0])
        if thr > 0:  # the last step's pair weights, made 0/1
            z = basis.latent(((w > thr) & basis.ok).float())[0]
    if inpaint is not None:  # the held entries exactly, whatever the last step did
        z = inpaint.apply(z[None], torch.zeros((), dtype=z.dtype), z[None])[0]
    mean = torch.as_tensor(stats.mean, dtype=z.dtype, device=z.device)
    std = torch.as_tensor(stats.std, dtype=z.dtype, device=z.device)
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
