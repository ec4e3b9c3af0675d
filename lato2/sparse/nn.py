"""Feature-wise layers on SparseTensors: the dense module applied to ``feats``, voxels kept.

Subclassing the dense modules keeps their parameter names and init, so checkpoints look like
ordinary ``nn.Linear`` / ``nn.LayerNorm`` ones.
"""

from __future__ import annotations

from torch import nn

from lato2.sparse.tensor import SparseTensor

_ACTIVATIONS: dict[str, type[nn.Module]] = {
    "relu": nn.ReLU,
    "gelu": nn.GELU,
    "silu": nn.SiLU,
    "tanh": nn.Tanh,
    "sigmoid": nn.Sigmoid,
}


class SparseLinear(nn.Linear):
    def forward(self, x: SparseTensor) -> SparseTensor:  # type: ignore[override]
        return x.replace(super().forward(x.feats))


class SparseLayerNorm(nn.LayerNorm):
    """LayerNorm over channels, per voxel."""

    def forward(self, x: SparseTensor) -> SparseTensor:  # type: ignore[override]
        return x.replace(super().forward(x.feats))


class SparseActivation(nn.Module):
    """A pointwise activation by name: one of relu, gelu, silu, tanh, sigmoid."""

    def __init__(self, name: str = "silu") -> None:
        super().__init__()
        if name not in _ACTIVATIONS:
            raise ValueError(f"unknown activation {name!r}; choose from {sorted(_ACTIVATIONS)}")
        self.name = name
        self.fn = _ACTIVATIONS[name]()

    def forward(self, x: SparseTensor) -> SparseTensor:
        return x.replace(self.fn(x.feats))

    def extra_repr(self) -> str:
        return self.name
