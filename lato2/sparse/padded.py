"""SparseTensor rows <-> a padded ``[B, L, C]`` batch, for dense per-sample transformers.

A flow transformer over a few hundred active cells per sample attends over the whole sample,
so it runs on a padded batch with a key-padding mask (`lato2.nn.masks`); these two maps move
features between the sparse layout and that batch. Both go through ``index_copy`` /
``index_select`` (a gather in the backward), so gradients are deterministic on CPU
(ARCHITECTURE.md, Determinism).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from lato2.sparse.tensor import SparseTensor


@dataclass(frozen=True)
class Padding:
    """Where each sparse row sits in the padded batch: ``flat`` [N] into ``B * length``."""

    flat: Tensor
    valid: Tensor  # [B, L] bool
    length: int


def padding_of(x: SparseTensor) -> Padding:
    """The padded layout of ``x``'s rows (sample-major, in row order)."""

    def build() -> Padding:
        counts, layout = x.batch_counts, x.layout
        length = max(int(counts.max()) if x.batch_size else 0, 1)
        b = x.coords[:, 0].long()
        pos = torch.arange(x.num_voxels, device=x.device) - layout[b]
        valid = torch.arange(length, device=x.device)[None] < counts[:, None]
        return Padding(b * length + pos, valid, length)

    return x.cached(("padding",), build)


def to_padded(x: SparseTensor, feats: Tensor | None = None) -> Tensor:
    """``feats`` (default ``x.feats``, any ``[N, ...]``) as ``[B, L, ...]``, zeros on padding."""
    f = x.feats if feats is None else feats
    p = padding_of(x)
    out = f.new_zeros(x.batch_size * p.length, *f.shape[1:])
    return out.index_copy(0, p.flat, f).view(x.batch_size, p.length, *f.shape[1:])


def from_padded(x: SparseTensor, dense: Tensor) -> Tensor:
    """The rows of ``x`` out of a padded ``[B, L, ...]`` batch: ``[N, ...]``."""
    p = padding_of(x)
    return dense.reshape(x.batch_size * p.length, *dense.shape[2:]).index_select(0, p.flat)
