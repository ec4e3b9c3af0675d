"""Losses shared by the V-VAE and the T-VAE."""

from __future__ import annotations

import torch
from torch import Tensor


def asymmetric_focal_loss(
    logits: Tensor,
    targets: Tensor,
    gamma_neg: float = 4.0,
    gamma_pos: float = 1.0,
    clip: float = 0.05,
    eps: float = 1e-8,
    neg_weight: float = 1.0,
) -> Tensor:
    """Asymmetric focal loss (Ridnik et al. 2021) as the first LATO uses it.

    Negatives are far more numerous than positives (pruning, edge candidates), so negatives
    get a stronger focusing exponent and a probability margin ``clip``: a negative with
    ``p <= clip`` costs nothing. The total is summed and divided by the number of positives
    (at least 1), not averaged, so the loss scale does not shrink as negatives are added.
    ``neg_weight`` scales the negative term: with gamma_neg = 4 a negative at p = 0.5 costs
    ~14x less than a positive there, too little when all N^2/2 pairs are scored at inference.
    """
    if logits.shape != targets.shape:
        raise ValueError(f"logits {tuple(logits.shape)} and targets {tuple(targets.shape)} differ")
    y = targets.to(logits.dtype)
    p = torch.sigmoid(logits)
    p_neg = (p - clip).clamp(min=0) if clip > 0 else p  # shifted probability of a negative
    loss_pos = y * torch.log(p.clamp(min=eps)) * (1 - p).pow(gamma_pos)
    loss_neg = (1 - y) * torch.log((1 - p_neg).clamp(min=eps)) * p_neg.pow(gamma_neg)
    return -(loss_pos + neg_weight * loss_neg).sum() / y.sum().clamp(min=1)


def gaussian_kl(mu: Tensor, logvar: Tensor) -> Tensor:
    """KL(N(mu, exp(logvar)) || N(0, I)) summed over the last dim (one value per token)."""
    logvar = logvar.clamp(-30.0, 20.0)
    return 0.5 * (mu.square() + logvar.exp() - 1.0 - logvar).sum(-1)
