"""V-VAE objective (paper eq. 3): per-level asymmetric focal prune loss + offset MSE + KL."""

from __future__ import annotations

from torch import Tensor

from lato2.config.vvae import VVAEConfig
from lato2.nn.losses import asymmetric_focal_loss, gaussian_kl
from lato2.vvae.model import VVAEOutput
from lato2.vvae.targets import VertexTargets


def vvae_loss(
    out: VVAEOutput, targets: VertexTargets, cfg: VVAEConfig
) -> tuple[Tensor, dict[str, float]]:
    """Weighted total and its parts (per-level focal ``prune_<res>``, ``offset``, ``kl`` and
    the fraction of true fine voxels reached, ``fine_recall``).

    The decoder must have run with ``targets`` (teacher forcing): every level's candidates
    then carry labels, and the fine survivors are exactly the reachable true voxels."""
    levels = out.decoded.levels
    if any(lv.labels is None for lv in levels):
        raise ValueError("vvae_loss needs a decoder output made with targets (teacher forcing)")
    weights = cfg.focal_level_weights or (1.0,) * len(levels)
    metrics: dict[str, float] = {}
    total = out.decoded.offsets.new_zeros(())
    for lv, w in zip(levels, weights, strict=True):
        focal = asymmetric_focal_loss(
            lv.logits, lv.labels, cfg.focal_gamma_neg, cfg.focal_gamma_pos, cfg.focal_clip
        )
        total = total + cfg.focal_weight * w * focal
        metrics[f"prune_{lv.res}"] = float(focal.detach())
    pred = out.decoded.offsets
    if cfg.offset_head:
        want, hit = targets.fine_offsets(out.decoded.coords)
        offset = (
            (pred[hit] - want[hit].to(pred.dtype)).square().mean()
            if bool(hit.any())
            else 0 * pred.sum()
        )
        total = total + cfg.offset_weight * offset
        metrics["offset"] = float(offset.detach())
    kl = gaussian_kl(out.posterior.mu.feats, out.posterior.logvar).mean()
    total = total + cfg.kl_weight * kl
    metrics["kl"] = float(kl.detach())
    n_true = max(int(targets.coords.shape[0]), 1)
    metrics["fine_recall"] = out.decoded.coords.shape[0] / n_true
    return total, metrics
