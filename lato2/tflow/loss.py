"""The T-Flow objective (paper eq. for L_T-Flow): rectified flow on normalised T-VAE latents.

``z_t = (1 - t) z + t eps`` with t from the configured distribution, target ``eps - z``, the
per-token squared error over real vertices (`lato2.flow.flow_loss`). c_g is dropped per
mesh with probability ``cg_dropout`` so the same network also runs without it (editing).
With ``objective: regress`` the same network instead maps the vertices straight to the
latent (Table 6's deterministic predictor). All draws use torch's global RNG, which the trainer seeds, checkpoints and restores.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lato2.config.tflow import TFlowConfig
from lato2.flow import flow_loss, interpolate, sample_times, velocity_target
from lato2.nn.io import unwrap
from lato2.tflow.data import FlowBatch


def tflow_loss(net: nn.Module, batch: FlowBatch, cfg: TFlowConfig) -> Tensor:
    b = batch.z.shape[0]
    if cfg.objective == "regress":  # Table 6's deterministic predictor: no noise, no time
        drop = torch.rand(b, device=batch.z.device) < cfg.cg_dropout
        ones = torch.ones(b, device=batch.z.device)
        z = net(torch.zeros_like(batch.z), ones, batch.coords, batch.valid, batch.occupancy, drop)
        return flow_loss(z, batch.z, batch.valid)
    t = sample_times(b, cfg.t_distribution, cfg.t_mean, cfg.t_std, device=batch.z.device)
    eps = torch.randn(batch.z.shape, device=batch.z.device, dtype=batch.z.dtype)
    drop = torch.rand(b, device=batch.z.device) < cfg.cg_dropout
    z_t = interpolate(batch.z, eps, t)
    v = net(z_t, t, batch.coords, batch.valid, batch.occupancy, drop)
    return flow_loss(v, velocity_target(batch.z, eps), batch.valid)


def loss_fn(net: nn.Module, batch: FlowBatch) -> tuple[Tensor, dict[str, float]]:
    """The `lato2.train` interface; ``net`` may be DDP-wrapped (forward goes through it)."""
    model = unwrap(net)
    loss = tflow_loss(net, batch.to(next(model.parameters()).device), model.config)
    return loss, {}
