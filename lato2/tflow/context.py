"""The geometric context c_g = 3DCNN(S) of the T-Flow (paper §3.2), as cross-attention tokens.

A dense conv3d stem over the occupancy, then stride-2 convs down to ``tokens_res^3`` cells
(as the authors' release: 64^3 -> 16^3), a linear map to the transformer width and a fixed 3D
sin-cos code of each cell, so the tokens say where in the shape they are. No batch statistics
(no BatchNorm): each mesh's tokens depend on its own occupancy only.
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor, nn

from lato2.nn.posenc import grid_positions, sincos_3d


class GeoContext(nn.Module):
    def __init__(self, res: int, channels: int, tokens_res: int, width: int) -> None:
        super().__init__()
        if res % tokens_res or (res // tokens_res) & (res // tokens_res - 1):
            raise ValueError(f"res {res} / tokens_res {tokens_res} must be a power of two")
        self.res = res
        self.stem = nn.Conv3d(1, channels, 3, padding=1)
        steps = (res // tokens_res).bit_length() - 1
        self.down = nn.ModuleList(
            nn.Conv3d(channels, channels, 3, stride=2, padding=1) for _ in range(steps)
        )
        self.proj = nn.Linear(channels, width)
        pos = sincos_3d(grid_positions(tokens_res), width)
        self.register_buffer("pos", pos, persistent=False)

    def forward(self, occupancy: Tensor) -> Tensor:
        """``[B,1,R,R,R]`` occupancy -> ``[B, tokens_res^3, width]`` tokens."""
        h = self.stem(occupancy.to(self.stem.weight.dtype))
        for conv in self.down:
            h = conv(F.silu(h))
        return self.proj(F.silu(h).flatten(2).transpose(1, 2)) + self.pos.to(h.dtype)
