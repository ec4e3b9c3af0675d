"""The V-Flow objective (paper eq. for L_V-Flow): rectified flow on normalised V-VAE latents.

``z_t = (1 - t) z + t eps`` on the cells of S with one t per mesh (`lato2.flow`), target
``eps - z``, the per-cell squared error (`flow_loss`; every cell counts the same, whichever
mesh holds it). Each step draws each mesh's condition afresh: ``cond_points`` of its stored
points with Gaussian noise of std ``cond_noise`` on the positions, dropped (null token) with
probability ``cond_dropout`` for classifier-free guidance. All draws use torch's global RNG,
which the trainer seeds, checkpoints and restores.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lato2.config.vflow import VFlowConfig
from lato2.flow import flow_loss, interpolate, sample_times, velocity_target
from lato2.flow.noise import draw
from lato2.nn.io import unwrap
from lato2.vflow.condition import gather_rows
from lato2.vflow.data import VFlowBatch


def condition_subset(
    points: Tensor,
    normals: Tensor,
    counts: Tensor,
    k: int,
    noise: float = 0.0,
    generator: torch.Generator | None = None,
) -> tuple[Tensor, Tensor]:
    """``k`` random points (+ normals) of each cloud ``[B,P,3]`` whose first ``counts[b]``
    rows are real: without replacement while a cloud has ``k``, cycling through it if not;
    positions get N(0, noise^2). Seeded by ``generator`` or torch's global RNG."""
    b, p, _ = points.shape
    score = draw("uniform", (b, p), generator, points.device)
    score = score.masked_fill(torch.arange(p, device=points.device)[None] >= counts[:, None], 2.0)
    order = score.argsort(dim=1)  # real rows first, in random order
    pick = torch.arange(k, device=points.device)[None] % counts.clamp_min(1)[:, None]
    idx = torch.gather(order, 1, pick)
    pts, nrm = gather_rows(points, idx), gather_rows(normals, idx)
    if noise > 0:
        pts = pts + noise * draw("normal", pts.shape, generator, points.device, pts.dtype)
    return pts, nrm


def vflow_loss(net: nn.Module, batch: VFlowBatch, cfg: VFlowConfig) -> Tensor:
    z = batch.z
    b, dev = z.batch_size, z.device
    pts, nrm = condition_subset(
        batch.points, batch.normals, batch.counts, cfg.cond_points, cfg.cond_noise
    )
    t = sample_times(b, cfg.t_distribution, cfg.t_mean, cfg.t_std, device=dev)
    eps = torch.randn(z.feats.shape, device=dev, dtype=z.feats.dtype)
    drop = torch.rand(b, device=dev) < cfg.cond_dropout
    rows = z.coords[:, 0].long()
    z_t = z.replace(interpolate(z.feats, eps, t, rows))
    v = net(z_t, t, batch.num_vertices, pts, nrm if cfg.cond_normals else None, drop)
    return flow_loss(v, velocity_target(z.feats, eps))


def loss_fn(net: nn.Module, batch: VFlowBatch) -> tuple[Tensor, dict[str, float]]:
    """The `lato2.train` interface; ``net`` may be DDP-wrapped (forward goes through it)."""
    model = unwrap(net)
    loss = vflow_loss(net, batch.to(next(model.parameters()).device), model.config)
    return loss, {}
