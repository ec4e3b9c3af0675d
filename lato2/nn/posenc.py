"""Fixed 3D sin-cos position codes for tokens on a grid (the geometric context's cells).

Each axis gets ``dim // 6`` frequencies ``base^(-k/F)`` on the integer cell index, as sin and
cos; the channels left over (``dim mod 6``) are zero. Fixed, not learned: the code of a cell
does not depend on which cells a training set happened to fill.
"""

from __future__ import annotations

import torch
from torch import Tensor


def sincos_3d(pos: Tensor, dim: int, base: float = 10000.0) -> Tensor:
    """Codes ``[..., dim]`` (float32) of integer positions ``[..., 3]``."""
    f = dim // 6
    if f < 1:
        raise ValueError(f"a 3D sin-cos code needs dim >= 6, got {dim}")
    freqs = base ** (-torch.arange(f, dtype=torch.float32, device=pos.device) / f)
    ang = (pos.float()[..., None] * freqs).flatten(-2)  # [..., 3F]
    code = torch.cat([ang.sin(), ang.cos()], dim=-1)
    return torch.nn.functional.pad(code, (0, dim - 6 * f))


def grid_positions(res: int, device: torch.device | str | None = None) -> Tensor:
    """Integer cells ``[res^3, 3]`` in the order ``Tensor.flatten`` gives a ``[X,Y,Z]`` grid."""
    r = torch.arange(res, device=device)
    return torch.stack(torch.meshgrid(r, r, r, indexing="ij"), dim=-1).reshape(-1, 3)
