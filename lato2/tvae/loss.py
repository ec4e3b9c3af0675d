"""The T-VAE objective (paper eq. 6): asymmetric focal loss over candidate pairs plus KL."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lato2.config.tvae import TVAEConfig
from lato2.nn.io import unwrap
from lato2.nn.losses import asymmetric_focal_loss, gaussian_kl
from lato2.tvae.batch import TopoBatch
from lato2.tvae.model import TVAE, TVAEOutput


def tvae_loss(out: TVAEOutput, batch: TopoBatch, config: TVAEConfig) -> dict[str, Tensor]:
    """``asl + kl_weight * kl`` over the candidate pairs (paper eq. 6), the negative term of
    the ASL scaled by ``neg_weight``; KL is the mean over real (non-padding) vertices of the
    per-vertex KL summed over latent channels."""
    if out.logits is None or batch.labels is None:
        raise ValueError("the T-VAE loss needs candidate pairs: collate with a generator")
    asl = asymmetric_focal_loss(
        out.logits,
        batch.labels,
        config.focal_gamma_neg,
        config.focal_gamma_pos,
        config.focal_clip,
        neg_weight=config.neg_weight,
    )
    kl = out.h.new_zeros(())
    if out.mu is not None and out.logvar is not None:
        kl = gaussian_kl(out.mu, out.logvar)[batch.valid].mean()
    return {"loss": asl + config.kl_weight * kl, "asl": asl.detach(), "kl": kl.detach()}


def model_loss(
    model: TVAE, batch: TopoBatch, generator: torch.Generator | None = None
) -> dict[str, Tensor]:
    """`tvae_loss` of one forward pass (candidates drawn with ``generator``)."""
    return tvae_loss(model(batch, generator=generator), batch, model.config)


def loss_fn(net: nn.Module, batch: TopoBatch) -> tuple[Tensor, dict[str, float]]:
    """The `lato2.train` interface; ``net`` may be DDP-wrapped (forward goes through it)."""
    model = unwrap(net)
    if not isinstance(model, TVAE):
        raise TypeError(f"expected a TVAE, got {type(model).__name__}")
    batch = batch.to(next(model.parameters()).device)
    parts = tvae_loss(net(batch), batch, model.config)
    return parts["loss"], {"asl": float(parts["asl"]), "kl": float(parts["kl"])}
