"""Vertex tokens: coordinates binned to ``bins`` per axis, then Fourier-embedded.

Binning follows the grid convention of `lato2.grid` (index ``floor((p + 0.5) * bins)``,
clamped); the de-quantised cell centre is rescaled to [-1, 1] for the Fourier features,
and the integer bins drive the 3D RoPE.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from lato2.nn.layers import FourierEmbed

_TOL = 1e-6


def quantize(coords: Tensor, bins: int) -> Tensor:
    """Integer bins ``[..., 3]`` of coordinates in [-0.5, 0.5]; anything else raises."""
    if not torch.isfinite(coords).all():
        raise ValueError("vertex coordinates contain NaN or inf")
    if coords.numel() and coords.abs().max() > 0.5 + _TOL:
        raise ValueError(
            f"vertex coordinates must lie in [-0.5, 0.5]^3 (normalised), max |x| = "
            f"{float(coords.abs().max()):.4g}"
        )
    return torch.floor((coords + 0.5) * bins).long().clamp(0, bins - 1)


def dequantize(ij: Tensor, bins: int) -> Tensor:
    """Cell centre of each bin, rescaled from [-0.5, 0.5] to [-1, 1]."""
    return (ij.float() + 0.5) * (2.0 / bins) - 1.0


class VertexEmbed(nn.Module):
    def __init__(self, bins: int, fourier_width: int, width: int) -> None:
        super().__init__()
        self.bins = bins
        self.fourier = FourierEmbed(fourier_width, width, max_log2=math.log2(bins) - 1)

    def forward(self, ij: Tensor) -> Tensor:
        return self.fourier(dequantize(ij, self.bins))
