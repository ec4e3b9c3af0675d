"""Flow-time embedding for adaLN conditioning (as TRELLIS / DiT).

The flows draw t in [0, 1]; the sinusoids see ``t * scale`` (1000, as TRELLIS), so their
frequencies (``max_period^(-k/half)``, the transformer's) resolve the small differences in t
that the sampler's late steps make. An MLP turns them into the conditioning vector.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def timestep_sinusoids(t: Tensor, dim: int, max_period: float = 10000.0) -> Tensor:
    """``[cos(t f_k), sin(t f_k)]`` of shape ``[B, dim]`` for times ``[B]`` (dim even)."""
    if dim % 2:
        raise ValueError(f"timestep sinusoid dim must be even, got {dim}")
    half = dim // 2
    freqs = torch.exp(
        -math.log(max_period) * torch.arange(half, dtype=torch.float32, device=t.device) / half
    )
    ang = t.float()[:, None] * freqs
    return torch.cat([ang.cos(), ang.sin()], dim=-1)


class TimestepEmbed(nn.Module):
    """t in [0, 1] ``[B]`` -> ``[B, width]``: sinusoids of ``t * scale``, then Linear-SiLU-Linear."""

    def __init__(self, width: int, freq_dim: int = 256, scale: float = 1000.0) -> None:
        super().__init__()
        if freq_dim % 2:
            raise ValueError(f"freq_dim must be even, got {freq_dim}")
        self.freq_dim, self.scale = freq_dim, scale
        self.fc1 = nn.Linear(freq_dim, width)
        self.fc2 = nn.Linear(width, width)

    def forward(self, t: Tensor) -> Tensor:
        if t.dim() != 1:
            raise ValueError(f"t must be [B], got shape {tuple(t.shape)}")
        h = timestep_sinusoids(t * self.scale, self.freq_dim).to(self.fc1.weight.dtype)
        return self.fc2(F.silu(self.fc1(h)))
