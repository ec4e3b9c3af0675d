"""The T-Flow objective (paper eq. for L_T-Flow): rectified flow on normalised T-VAE latents.

``z_t = (1 - t) z + t eps`` with t from the configured distribution, target ``eps - z``, the
per-token squared error over real vertices (`lato2.flow.flow_loss`). c_g is dropped per
mesh with probability ``cg_dropout`` so the same network also runs without it (editing).
With ``objective: regress`` the same network instead maps the vertices straight to the
latent (Table 6's deterministic predictor). All draws use torch's global RNG, which the trainer seeds, checkpoints and restores.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lato2.config.tflow import TFlowConfig
from lato2.flow import flow_loss, interpolate, sample_times, velocity_target
from lato2.nn.io import unwrap
from lato2.tflow.data import FlowBatch


def tflow_loss(net: nn.Module, batch: FlowBatch, cfg: TFlowConfig) -> Tensor:
    return tflow_losses(net, batch, cfg)[0]


def tflow_losses(
    net: nn.Module, batch: FlowBatch, cfg: TFlowConfig
) -> tuple[Tensor, dict[str, float]]:
    """The loss and its logged parts. With the sketch parametrisation the flow term is the
    clean-latent MSE: ``v - v* = (z - z0) / t``, so it is the paper's velocity MSE times
    ``t^2``, which keeps the t -> 0 end (weight 1 / t^2) from swamping the batch. The pair
    BCE against the true neighbours (``edge_weight``) teaches the head what the basis needs.

    The sketch's data latent is the basis applied to the true neighbours, not the cached
    posterior mean: the mean also holds the (tiny) encoder part and, at a vertex with a true
    neighbour beyond its K candidates, a component outside the basis's span that the ridge
    solve magnifies (half the norm on such meshes); no pair weights can reach either. That
    latent decodes nearly as well as the mean (docs/experiments.md)."""
    b, dev = batch.z.shape[0], batch.z.device
    z = batch.z
    if cfg.parametrisation == "sketch":
        if batch.basis is None or batch.labels is None:
            raise ValueError("the sketch parametrisation needs batches with a basis and labels")
        z = batch.basis.latent(batch.labels).masked_fill(~batch.valid[..., None], 0.0)
    if cfg.objective == "regress":  # Table 6's deterministic predictor: no noise, no time
        drop = torch.rand(b, device=dev) < cfg.cg_dropout
        t, z_t = torch.ones(b, device=dev), torch.zeros_like(z)
        eps = None
    else:
        t = sample_times(b, cfg.t_distribution, cfg.t_mean, cfg.t_std, device=dev)
        eps = torch.randn(z.shape, device=dev, dtype=z.dtype)
        drop = torch.rand(b, device=dev) < cfg.cg_dropout
        z_t = interpolate(z, eps, t)
    args = (z_t, t, batch.coords, batch.valid, batch.occupancy, drop, batch.basis)
    out = net(*args, details=True, guess=_first_guess(net, args, cfg))
    if cfg.parametrisation == "velocity":
        target = z if eps is None else velocity_target(z, eps)
        return flow_loss(out.v, target, batch.valid), {}
    assert out.z0 is not None and out.logits is not None and batch.basis is not None
    x0 = flow_loss(out.z0, z, batch.valid)
    bce = _pair_bce(out.logits, batch.labels, batch.basis.ok)
    return x0 + cfg.edge_weight * bce, {
        "x0_mse": float(x0.detach()),
        "pair_bce": float(bce.detach()),
    }


SELF_CONDITION_RATE = 0.5  # Bit Diffusion's share of batches that see their first pass


def _first_guess(net: nn.Module, args: tuple, cfg: TFlowConfig) -> Tensor | None:
    """Self-conditioning: on ``SELF_CONDITION_RATE`` of the batches the flow's own pair
    weights from a first pass at the same inputs (no gradient, through the bare module so
    that DDP sees one forward), else None, as at a sampler's first step."""
    if not cfg.self_condition or cfg.objective == "regress":
        return None
    if float(torch.rand(())) >= SELF_CONDITION_RATE:
        return None
    with torch.no_grad():
        first = unwrap(net)(*args, details=True)
    return torch.sigmoid(first.logits.float())


def _pair_bce(logits: Tensor, labels: Tensor, ok: Tensor) -> Tensor:
    """Mean BCE over the real candidate pairs (a token-budget batch, like `flow_loss`)."""
    per = F.binary_cross_entropy_with_logits(logits, labels, reduction="none")
    w = ok.to(per.dtype)
    return (per * w).sum() / w.sum().clamp_min(1.0)


def loss_fn(net: nn.Module, batch: FlowBatch) -> tuple[Tensor, dict[str, float]]:
    """The `lato2.train` interface; ``net`` may be DDP-wrapped (forward goes through it)."""
    model = unwrap(net)
    return tflow_losses(net, batch.to(next(model.parameters()).device), model.config)
