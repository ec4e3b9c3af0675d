"""The rectified-flow objective shared by the V-Flow and the T-Flow.

Time convention (ARCHITECTURE.md): ``z_t = (1 - t) z + t eps``, t=0 is data, t=1 is noise, and
the model regresses the constant velocity ``eps - z`` of that straight path. Latents are
channels-last: a flat token set ``[N, C]`` (sparse cells or per-vertex tokens concatenated over
a batch, with a ``batch`` index [N] mapping rows to samples, as ``lato2.data.collate`` and
``SparseTensor`` produce) or a dense ``[B, ..., C]`` tensor.

Unlike TRELLIS this has no ``sigma_min``: with sigma_min = 1e-5 the t=1 end is not exactly pure
noise and the target gains a (1 - sigma_min) factor, a difference far below fp32 training noise
that would only complicate the one convention both flows share.
"""

from __future__ import annotations

import torch
from torch import Tensor


def expand_time(t: Tensor | float, like: Tensor, batch: Tensor | None = None) -> Tensor:
    """``t`` shaped to broadcast against ``like``.

    ``t`` may be a scalar (one time for every row, as in the sampler), a per-sample ``[B]``
    tensor for dense ``like`` of shape ``[B, ...]``, or a per-sample ``[B]`` tensor with
    ``batch`` ([N] int, sample of each row) for a flat token set ``like`` of shape ``[N, ...]``.
    """
    t = torch.as_tensor(t, dtype=like.dtype, device=like.device)
    if t.ndim == 0:
        return t
    if t.ndim != 1:
        raise ValueError(f"t must be a scalar or [B], got shape {tuple(t.shape)}")
    if batch is not None:
        if batch.shape != like.shape[:1]:
            raise ValueError(f"batch has shape {tuple(batch.shape)}, rows are {like.shape[0]}")
        t = t.index_select(0, batch.to(device=t.device, dtype=torch.long))
    elif t.shape[0] != like.shape[0]:
        raise ValueError(f"t has {t.shape[0]} entries for {like.shape[0]} rows; pass batch=")
    return t.reshape(-1, *([1] * (like.ndim - 1)))


def interpolate(z: Tensor, eps: Tensor, t: Tensor | float, batch: Tensor | None = None) -> Tensor:
    """``z_t = (1 - t) z + t eps`` (t broadcast per sample, see ``expand_time``)."""
    if z.shape != eps.shape:
        raise ValueError(f"z {tuple(z.shape)} and eps {tuple(eps.shape)} differ in shape")
    tt = expand_time(t, z, batch)
    return (1 - tt) * z + tt * eps


def velocity_target(z: Tensor, eps: Tensor) -> Tensor:
    """``eps - z``: d z_t / d t along the straight path, the regression target."""
    return eps - z


def flow_loss(pred: Tensor, target: Tensor, weights: Tensor | None = None) -> Tensor:
    """Mean squared error per token (mean over the last, channel axis), then the weighted mean
    over tokens.

    Every valid token counts equally, whichever sample it belongs to. The T-Flow batches by a
    token budget, so a per-sample mean would make a token of a 50-vertex mesh weigh 100 times
    one of a 5,000-vertex mesh and tie the loss scale to the batch's composition; the
    per-token mean is also what TRELLIS's sparse flows use (an MSE over all feats of the batch).

    ``weights`` (shape ``pred.shape[:-1]``, bool or float) marks valid tokens (e.g. the padding
    mask of a dense ``[B, L, C]`` batch) or weights them; None: all tokens, weight 1. A batch
    with no valid token gives 0 (still attached to the graph) rather than NaN.
    """
    if pred.shape != target.shape:
        raise ValueError(f"pred {tuple(pred.shape)} and target {tuple(target.shape)} differ")
    per_token = (pred - target).square().mean(dim=-1)
    if weights is None:
        weights = torch.ones_like(per_token)
    if weights.shape != per_token.shape:
        raise ValueError(f"weights {tuple(weights.shape)}, tokens {tuple(per_token.shape)}")
    w = weights.to(per_token.dtype)
    total = w.sum()
    return (per_token * w).sum() / total.clamp_min(torch.finfo(w.dtype).tiny)
