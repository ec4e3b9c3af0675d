"""Sampling a V-VAE latent on a structure S for a condition cloud and a vertex count.

The condition subset and the noise come from ``generator_for(seed, ..., key)``, so a sample
depends on (seed, key) only, not on the device or on what else is generated. The Euler
sampler runs t from 1 to 0 (`lato2.flow.sample`), with classifier-free guidance
``(1 + w) v_cond - w v_uncond`` (`lato2.flow.guided`; the unconditional pass sees the null
token, as in training's dropped condition). The result is denormalised with the
train-split stats the flow was trained on.

This module is the V-Flow's whole inference side: how a flow is sampled (`Sampler`, read
from params by `sampler_of`), its loading (`VertexModels`), the latent, and its V-VAE
decoding into vertices (`generate_vertices`). Generation and the `train-vflow` scores both
call it; it imports no training code, so `lato2 generate` never loads the trainer.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from lato2.config import Params
from lato2.data.latent_stats import LatentStats
from lato2.flow import generator_for, guided, noise_like, sample
from lato2.flow.trained import TrainedFlow, load_trained
from lato2.nn.cell_points import CellCloud
from lato2.sparse import SparseTensor
from lato2.vflow.loss import condition_subset
from lato2.vflow.model import VFlow
from lato2.vflow.structure import PointStructure
from lato2.vvae.model import VVAE, decoded_vertices


@dataclass(frozen=True)
class Sampler:
    """How a flow is sampled: Euler steps, CFG weight, time rescale, seed, S's dilation."""

    steps: int
    cfg: float
    rescale: float
    seed: int
    dilation: int = 0
    count_decode: bool = False  # the V-VAE keeps the N most probable voxels (`VVAE.decode`)


def sampler_of(params: Params, steps: int | None = None, cfg: float | None = None,
               seed: int | None = None) -> Sampler:  # fmt: skip
    """The `Sampler` that params name; a command's ``--steps``/``--cfg``/``--seed`` override
    (None keeps the params' value)."""
    v = params.vflow
    return Sampler(
        v.steps if steps is None else steps,
        v.cfg if cfg is None else cfg,
        v.rescale,
        params.seed if seed is None else seed,
        params.latents.dilation,
        params.generate.count_control == "decode",
    )


VertexModels = TrainedFlow[VFlow, VVAE]
"""The vertex half's trained models: the V-Flow, the train-split latent statistics it
samples in, and the V-VAE that decodes its latents into vertices."""


def load_vertex_models(vflow_dir: str | Path, vvae_dir: str | Path) -> VertexModels:
    models = load_trained(VFlow, vflow_dir, VVAE, vvae_dir)
    if models.vae.config.latent_channels != models.flow.config.latent_channels:
        raise ValueError(f"{vflow_dir}: the V-Flow and the V-VAE disagree on latent channels")
    return models


def condition_tensors(
    model: VFlow, points: np.ndarray, normals: np.ndarray | None, seed: int, key: str
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """The model's ``cond_points`` of a cloud ``[P,3]`` (seeded subset, no noise) as
    ``[1,k,3]`` tensors; normals are zeros when the model reads them but none are given."""
    device = next(model.parameters()).device
    pts = torch.as_tensor(np.asarray(points, np.float32), device=device)[None]
    nrm = (
        torch.zeros_like(pts)
        if normals is None
        else torch.as_tensor(np.asarray(normals, np.float32), device=device)[None]
    )
    counts = torch.tensor([pts.shape[1]], device=device)
    gen = generator_for(seed, "vflow-condition", key)
    p, n = condition_subset(pts, nrm, counts, model.config.cond_points, 0.0, gen)
    return p, (n if model.config.cond_normals else None)


def on_cells(cells: np.ndarray, feats: torch.Tensor, res: int) -> SparseTensor:
    """One sample's latent ``feats [C,ch]`` on the cells ``[C,3]`` of S (batch index 0)."""
    coords = torch.zeros(len(cells), 4, dtype=torch.long)
    coords[:, 1:] = torch.as_tensor(np.asarray(cells), dtype=torch.long)
    return SparseTensor(coords.to(feats.device), feats, res, 1)


@torch.no_grad()
def sample_latent(
    model: VFlow,
    stats: LatentStats,
    cells: np.ndarray,
    points: np.ndarray,
    normals: np.ndarray | None,
    num_vertices: int,
    steps: int,
    cfg: float,
    seed: int,
    key: str,
    rescale: float = 1.0,
) -> SparseTensor:
    """A denormalised V-VAE latent on ``cells [C,3]`` (one sample, batch index 0)."""
    model.eval()
    device = next(model.parameters()).device
    c = model.config
    pts, nrm = condition_tensors(model, points, normals, seed, key)
    n = torch.tensor([num_vertices], device=device)
    noise = noise_like((len(cells), c.latent_channels), generator_for(seed, "vflow", key), device)
    shell = on_cells(cells, noise, c.latent_res)
    keep = torch.zeros(1, dtype=torch.bool, device=device)

    tokens = model.condition(pts, nrm)  # once: the condition is the same at every step

    def model_fn(z: torch.Tensor, t: torch.Tensor, cond: tuple | None) -> torch.Tensor:
        if cond is None:  # the null condition, as a dropped one in training
            return model(shell.replace(z), t.reshape(1), n)
        return model(shell.replace(z), t.reshape(1), n, pts, nrm, keep, tokens=tokens)

    velocity = guided(model_fn, (), None, cfg)
    z = sample(velocity, noise, steps, rescale)
    mean = torch.as_tensor(stats.mean, dtype=z.dtype, device=device)
    std = torch.as_tensor(stats.std, dtype=z.dtype, device=device)
    return shell.replace(z * std + mean)


@torch.no_grad()
def generate_vertices(
    models: VertexModels,
    points: np.ndarray,
    normals: np.ndarray | None,
    num_vertices: int,
    sampler: Sampler,
    key: str,
    cells: np.ndarray | None = None,
    oversample: int = 1,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The V-Flow's latent on the structure S ``cells [C,3]`` at its ``latent_res`` (None:
    the occupied cells of ``points``, `PointStructure`) for the condition ``points``
    (+ ``normals``), and the V-VAE's decoding: (S cells [C,3], fine cells [n,3], vertex
    positions [n,3]) in [-0.5, 0.5]. A caller that chose S (`lato2.generate.pipeline`'s
    ``structure_fn``) passes it, so the flow samples on exactly that S. With count control at
    decoding the V-VAE keeps ``oversample`` x ``num_vertices`` voxels (candidates that
    `lato2.generate.refine.thin` brings back to the count); the V-Flow's count factor is
    ``num_vertices`` either way."""
    if cells is None:
        cells = PointStructure(sampler.dilation)(points, models.flow.config.latent_res)
    z = sample_latent(
        models.flow, models.stats, cells, points, normals, num_vertices,
        sampler.steps, sampler.cfg, sampler.seed, key, sampler.rescale,
    )  # fmt: skip
    count = num_vertices * oversample if sampler.count_decode else None
    return (cells, *decode_latent(models.vae, z, count, points, normals))


def decode_latent(
    vvae: VVAE,
    z: SparseTensor,
    count: int | None,
    points: np.ndarray | None = None,
    normals: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The V-VAE's fine cells ``[n,3]`` and vertex positions ``[n,3]`` of one latent (the
    ``count`` most probable voxels, or its thresholds' choice when None). A
    ``decoder_points`` V-VAE reads the surface ``points`` (+ ``normals``, zeros when None)
    at every level; any other ignores them."""
    cloud = None
    if vvae.config.decoder_points:
        if points is None:
            raise ValueError("this V-VAE decodes on the surface points: pass the condition's")
        p = torch.as_tensor(np.asarray(points, np.float32), device=z.feats.device)
        n = torch.zeros_like(p) if normals is None else torch.as_tensor(normals).to(p)
        cloud = CellCloud.of_padded(p[None], n[None])
    decoded = vvae.eval().decode(z, num_vertices=count, cloud=cloud)
    return decoded_vertices(decoded, vvae.fine_res)[0]
