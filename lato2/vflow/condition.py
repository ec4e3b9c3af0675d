"""Point-cloud condition for the V-Flow: global tokens (farthest-point groups through a
small PointNet, `PointCondition`); the per-cell point features are `lato2.nn.cell_points`.

``cond_tokens`` centres are picked by farthest-point sampling (deterministic: the first is
the point farthest from the cloud's mean), each groups its ``cond_group`` nearest points, and
a shared MLP on (offset to the centre, normal) is max-pooled per group; the centre's Fourier
code is added. Max-pooling over a set and FPS make the tokens independent of the input point
order (up to ties), so a condition file's order never changes the sample. Pure torch.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lato2.nn.layers import FourierEmbed

# offsets of a group are ~ the FPS spacing (~0.05 of the unit cube for 64 tokens): this
# brings them to ~O(1) for the MLP
OFFSET_SCALE = 10.0


def farthest_points(x: Tensor, m: int) -> Tensor:
    """Indices ``[B,m]`` of ``m`` farthest-point samples of ``x [B,P,3]``."""
    b, p, _ = x.shape
    if m > p:
        raise ValueError(f"cannot pick {m} farthest points of {p}")
    far = (x - x.mean(1, keepdim=True)).square().sum(-1).argmax(1)
    dist = torch.full((b, p), float("inf"), device=x.device, dtype=x.dtype)
    out = torch.empty(b, m, dtype=torch.long, device=x.device)
    rows = torch.arange(b, device=x.device)
    for k in range(m):
        out[:, k] = far
        d = (x - x[rows, far][:, None]).square().sum(-1)
        dist = torch.minimum(dist, d)
        far = dist.argmax(1)
    return out


def gather_rows(x: Tensor, idx: Tensor) -> Tensor:
    """``x [B,P,C]`` at ``idx [B,...]`` -> ``[B,...,C]``."""
    flat = idx.reshape(idx.shape[0], -1)
    out = torch.gather(x, 1, flat[..., None].expand(-1, -1, x.shape[-1]))
    return out.reshape(*idx.shape, x.shape[-1])


class PointCondition(nn.Module):
    """``points [B,P,3]`` (+ ``normals``) -> tokens ``[B, tokens, out_dim]``."""

    def __init__(
        self,
        tokens: int,
        group: int,
        width: int,
        out_dim: int,
        normals: bool = True,
        fourier_width: int = 48,
    ) -> None:
        super().__init__()
        self.tokens, self.group, self.normals = tokens, group, normals
        self.mlp1 = nn.Linear(6 if normals else 3, width)
        self.mlp2 = nn.Linear(width, width)
        self.proj = nn.Linear(width, out_dim)
        self.centre = FourierEmbed(fourier_width, out_dim, max_log2=5.0)
        self.norm = nn.LayerNorm(out_dim)

    def forward(self, points: Tensor, normals: Tensor | None = None) -> Tensor:
        if points.dim() != 3 or points.shape[-1] != 3:
            raise ValueError(f"points must be [B,P,3], got {tuple(points.shape)}")
        if self.normals and (normals is None or normals.shape != points.shape):
            raise ValueError("this condition encoder reads normals [B,P,3] with the points")
        x = points.float()
        centres = gather_rows(x, farthest_points(x, self.tokens))  # [B,M,3]
        d = torch.cdist(centres, x)  # [B,M,P]
        knn = d.topk(min(self.group, x.shape[1]), dim=-1, largest=False).indices
        local = (gather_rows(x, knn) - centres[:, :, None]) * OFFSET_SCALE
        if self.normals:
            assert normals is not None
            local = torch.cat([local, gather_rows(normals.float(), knn)], dim=-1)
        h = self.mlp2(F.gelu(self.mlp1(local))).amax(dim=2)  # [B,M,W]
        return self.norm(self.proj(F.gelu(h)) + self.centre(2.0 * centres))
