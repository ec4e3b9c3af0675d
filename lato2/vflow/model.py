"""Vertex flow (paper §3.1): the velocity v(z_t, t, N, c) over the V-VAE latent on S.

One token per active cell of the structure S (a `SparseTensor` at ``latent_res``): a linear
projection of its noisy latent plus a fixed sin-cos code of its cell, with 3D RoPE on the
integer cells in self-attention. The whole sample attends at once (a padded batch,
`lato2.sparse.padded`): at the latent grid S holds a few hundred to a few thousand cells.
Each `FlowBlock` is adaLN-Zero on ``t_embed(t) + count_embed(log2 N)`` (the paper's vertex
count control c_vn), self-attention, cross-attention to the point-cloud condition tokens
(`PointCondition`), then an MLP. A dropped condition (CFG) sees one learned null token. The
output layer is zero-initialised (TRELLIS): a fresh model predicts v = 0. Time follows
`lato2.flow`: ``z_t = (1 - t) z + t eps``, t = 0 is data. Nothing depends on the row order of
the cells within a sample (no index embedding), so the velocity is permutation-equivariant.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lato2.config.vflow import VFlowConfig
from lato2.nn.cell_points import CellCloud, CellPoints
from lato2.nn.cross import null_context
from lato2.nn.flow_block import FlowBlock
from lato2.nn.io import register_model
from lato2.nn.layers import Rope3D, zero_init
from lato2.nn.masks import AttnMask, KeyPaddingMask, NeighbourMask
from lato2.nn.posenc import sincos_3d
from lato2.nn.timestep import TimestepEmbed
from lato2.sparse import SparseTensor, from_padded, padding_of, to_padded
from lato2.vflow.condition import PointCondition

COUNT_SCALE = 10.0  # c_vn = log2 N enters the MLP as c_vn / 10: ~0.2..1.4 for 4..16k vertices


@register_model
class VFlow(nn.Module):
    def __init__(self, config: VFlowConfig | None = None) -> None:
        super().__init__()
        c = self.config = config if config is not None else VFlowConfig()
        self.z_in = nn.Linear(c.latent_channels, c.width)
        self.pos = nn.Linear(c.pos_width, c.width)
        self.rope = Rope3D(c.width // c.heads, c.rope_base) if c.rope else None
        self.t_embed = TimestepEmbed(c.width, c.time_freq_dim)
        self.count_embed = nn.Sequential(
            nn.Linear(1, c.width), nn.SiLU(), nn.Linear(c.width, c.width)
        )
        self.cond = PointCondition(
            c.cond_tokens, c.cond_group, c.cond_width, c.width, c.cond_normals, c.fourier_width
        )
        self.cell_points = (
            CellPoints(c.cond_width, c.width, c.cond_normals) if c.cond_local else None
        )
        self.null = nn.Parameter(torch.randn(1, 1, c.width) * 0.02)
        self.blocks = nn.ModuleList(
            FlowBlock(c.width, c.heads, c.width, c.width, c.mlp_ratio, c.qk_norm, c.qk_logit_scale)
            for _ in range(c.depth)
        )
        self.out = zero_init(nn.Linear(c.width, c.latent_channels))

    def forward(
        self,
        z_t: SparseTensor,
        t: Tensor,
        num_vertices: Tensor,
        points: Tensor | None = None,
        normals: Tensor | None = None,
        drop: Tensor | None = None,
        tokens: Tensor | None = None,
    ) -> Tensor:
        """Velocity ``[N,C]`` on the rows of ``z_t`` (cells of S, latent ``[N,C]``) at times
        ``t [B]`` for vertex counts ``num_vertices [B]``. Condition: ``points [B,P,3]`` in
        [-0.5, 0.5] (+ ``normals``), whose global ``tokens`` a sampler may pass precomputed
        (`condition`, once, not at every step); no points, or ``drop [B]`` True: the null
        token and no per-cell point features (``cond_local``)."""
        c = self.config
        self._check(z_t, t, num_vertices, drop)
        pad = padding_of(z_t)
        cells = to_padded(z_t, z_t.coords[:, 1:].long())  # [B,L,3]
        h = self.z_in(z_t.feats) + self.pos(sincos_3d(z_t.coords[:, 1:], c.pos_width))
        if self.cell_points is not None and points is not None:
            cloud = CellCloud.of_padded(points, normals, None if drop is None else ~drop)
            h = h + self.cell_points(z_t, cloud)
        x = to_padded(z_t, h)
        count = torch.log2(num_vertices.float().clamp_min(1.0))[:, None] / COUNT_SCALE
        cond = self.t_embed(t) + self.count_embed(count.to(x.dtype))
        if tokens is None and points is not None:
            tokens = self.cond(points, normals)
        ctx, ctx_mask = null_context(self.null, tokens, drop, z_t.batch_size)
        if c.attention == "knn":
            mask: AttnMask | None = NeighbourMask.knn(cells.float(), pad.valid, c.attn_k)
        else:
            mask = None if bool(pad.valid.all()) else KeyPaddingMask(pad.valid)
        cs = self.rope.angles(cells) if self.rope is not None else None
        for blk in self.blocks:
            x = blk(x, cond, ctx, mask, ctx_mask, cs, c.dense_mask_max_n)
        return from_padded(z_t, self.out(F.layer_norm(x, x.shape[-1:])))

    def condition(self, points: Tensor, normals: Tensor | None = None) -> Tensor:
        """The condition tokens ``[B,M,width]`` of a cloud (what `forward` cross-attends to)."""
        return self.cond(points, normals)

    def _check(self, z_t: SparseTensor, t: Tensor, n: Tensor, drop: Tensor | None) -> None:
        c, b = self.config, z_t.batch_size
        if z_t.num_channels != c.latent_channels or z_t.res != c.latent_res:
            raise ValueError(
                f"z_t has {z_t.num_channels} channels at res {z_t.res}; the model takes "
                f"{c.latent_channels} at {c.latent_res}"
            )
        if t.shape != (b,) or n.shape != (b,):
            raise ValueError(f"t {tuple(t.shape)} and num_vertices {tuple(n.shape)} must be [{b}]")
        if drop is not None and (drop.shape != (b,) or drop.dtype != torch.bool):
            raise ValueError("drop must be a [B] bool tensor")
