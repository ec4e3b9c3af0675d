"""Building blocks of the V-VAE on `lato2.sparse` tensors.

Each block maps a SparseTensor to one on the same voxels (or, for `DownBlock`, their parents).
Residual branches end in a zero-initialised layer, so a fresh block is the identity and deep
stacks start stable.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from lato2.data.vdf import PSEUDO_THIRD_MODES
from lato2.grid import to_offset_tensor, voxelize_tensor
from lato2.nn.layers import MLP, FourierEmbed
from lato2.sparse import (
    SparseCrossAttention,
    SparseDownConv3d,
    SparseSelfAttention,
    SparseTensor,
    SubMConv3d,
    scatter_pool,
)
from lato2.sparse.pool import segment_reduce

VDF_REACH = 2.0  # VDF vertex positions are clipped at this many half-voxels of the pool grid


def _zero_(layer: nn.Module) -> nn.Module:
    for p in layer.parameters():
        nn.init.zeros_(p)
    return layer


class PosEmbed(nn.Module):
    """Fourier features of the voxel centres (in [-1,1]) added to the features: attention
    itself is blind to where a voxel is."""

    def __init__(self, dim: int, freqs: int = 6) -> None:
        super().__init__()
        self.embed = FourierEmbed(6 * freqs, dim, max_log2=freqs - 1)
        # zero at init: a random position code is as large as the content and, after the
        # next LayerNorm, drowns it; where position helps, it is learned
        _zero_(self.embed.proj)

    def forward(self, x: SparseTensor) -> SparseTensor:
        unit = (x.coords[:, 1:].to(x.dtype) + 0.5) * (2.0 / x.res) - 1.0
        return x.replace(x.feats + self.embed(unit))


class LatentSkip(nn.Module):
    """Each decoder voxel reads its ancestor latent token and its position inside that
    latent cell: an implicit local decoder, as in convolutional occupancy networks.

    The position is a learned code per sub-cell (``scale^3`` of them at this level) and it
    meets the token through a product, ``A z * E[pos] + C z + D[pos]``: "is there a vertex
    at q" is then a per-position linear read-out of the token, which a concat-MLP (or a
    chain of subdivisions) learns far more slowly. Without this path the fine levels see
    the latent only through thin subdivisions, and at the default scale they barely learned
    (docs/experiments.md)."""

    def __init__(self, ctx_dim: int, out: int, scale: int, hidden: int = 64) -> None:
        super().__init__()
        self.scale = scale
        self.pos = nn.Embedding(scale**3, 2 * hidden)
        nn.init.normal_(self.pos.weight, std=1.0)
        self.ctx = nn.Linear(ctx_dim, 2 * hidden)
        self.out = nn.Linear(hidden, out)

    def forward(self, x: SparseTensor, ctx: Tensor, ancestor: Tensor) -> SparseTensor:
        """``ctx`` [L,C] latent tokens; ``ancestor`` [N] the token row of each voxel of x."""
        s = self.scale
        local = x.coords[:, 1:] % s
        # index_select, not [ancestor]: its backward sums in a fixed order on any thread
        # count (advanced indexing's does not on CPU), so retrains stay byte-identical
        a_mul, a_add = self.ctx(ctx).index_select(0, ancestor).chunk(2, dim=1)
        b_mul, b_add = self.pos((local[:, 0] * s + local[:, 1]) * s + local[:, 2]).chunk(2, dim=1)
        h = nn.functional.gelu(a_mul * b_mul + a_add + b_add)
        return x.replace(x.feats + self.out(h))


class PointEncoder(nn.Module):
    """PointNet with local pooling: per-point MLP, max-pool per voxel, concatenate the pooled
    feature back to its points, second MLP, then scatter-mean into the voxels.

    Points see their offset to their voxel centre (not the absolute position), so the
    features are translation-equivariant at the voxel level. The offset and the three VDF
    vertex positions (relative to the same centre) enter as Fourier features resolving
    ``2^-detail`` of a voxel, so a coarse pooling grid can still hold fine positions."""

    def __init__(self, width: int, out_channels: int, detail: int = 0) -> None:
        super().__init__()
        self.fourier = FourierEmbed(6 * (detail + 2), width, max_log2=detail + 1)
        self.mlp1 = MLP(4 * width + 12, width, width)
        self.mlp2 = MLP(2 * width, width, out_channels)

    def forward(
        self,
        points: Tensor,
        normals: Tensor,
        vdf: Tensor,
        batch: Tensor,
        res: int,
        batch_size: int,
    ) -> SparseTensor:
        ijk = voxelize_tensor(points, res)
        off = to_offset_tensor(points, ijk, res)
        unit, verts = vdf_features(vdf, off, res)
        pos = self.fourier(torch.cat([off[:, None], verts], dim=1)).flatten(1)
        h = self.mlp1(torch.cat([pos, normals, unit], dim=1))
        pooled, p2v = scatter_pool(batch, ijk, h, res, batch_size, reduce="max")
        h = self.mlp2(torch.cat([h, pooled.feats.index_select(0, p2v)], dim=1))
        return pooled.replace(segment_reduce(h, p2v, pooled.num_voxels, "mean"))


class VertexPool(nn.Module):
    """The VDF's own vertices, pooled into the voxel that holds each.

    With a raw VDF, ``p + d`` is a mesh vertex (except an edge point's third, pseudo slot,
    see `lato2.data.vdf.PSEUDO_THIRD_MODES`). Each distinct fine cell those vertices land in
    contributes a code plus a linear map of its mean sub-voxel offset; a pooling voxel sums
    them. The sum is a linear sketch of which sub-cells hold vertices, which the decoder
    reads back per position (`LatentSkip`, and `level_codes` as a matched filter). Learning
    it from Fourier features through the point MLP and a mean over points (weighted by how
    many points see each vertex) was what the encoder was slowest at.

    ``tree=False``: one learned code per fine sub-cell (``scale^3``). ``tree=True``: a fine
    cell's code is the sum of one code per decoder level of the sub-cell holding it there
    (``8, 64, ..., scale^3`` codes), so every level's matched filter reads its own code
    against the cross-talk of a few codes per vertex, instead of summing the fine codes of
    many sub-cells (a coarse voxel's sum drowns in its cross-talk)."""

    def __init__(
        self, out_channels: int, scale: int, tree: bool = False, fourier: bool = False
    ) -> None:
        super().__init__()
        self.scale, self.tree = scale, tree
        self.levels = int(round(math.log2(scale))) if scale > 1 else 0
        if 2**self.levels != scale:
            raise ValueError(f"VertexPool scale must be a power of 2, got {scale}")
        if fourier and tree:
            raise ValueError("fourier codes are one code per fine sub-cell: turn sketch_tree off")
        sizes = [8**k for k in range(1, self.levels + 1)] if tree else [scale**3]
        self.codes = nn.ModuleList(nn.Embedding(n, out_channels) for n in sizes)
        for code in self.codes:
            # unit squared norm per code: a matched filter then reads a vertex's own code as
            # ~1 and another's as ~N(0, 1/C)
            nn.init.normal_(code.weight, std=out_channels**-0.5)
        if fourier:
            self.codes[0].weight.data.copy_(fourier_codes(scale, out_channels))
            self.codes[0].weight.requires_grad_(False)
        self.offset = _zero_(nn.Linear(3, out_channels))  # learned; noise on the codes at init

    def level_codes(self, k: int) -> Tensor:
        """The code of each sub-cell at decoder level ``k`` (0 = the first subdivision,
        ``(2^(k+1))^3`` sub-cells of a pooling voxel), for the decoder's matched filter."""
        s = 2 ** (k + 1)
        if self.tree:
            return self.codes[k].weight
        big = self.scale
        w = self.codes[0].weight.view(s, big // s, s, big // s, s, big // s, -1)
        return w.sum((1, 3, 5)).reshape(s**3, -1)

    def _code(self, cell: Tensor) -> Tensor:
        if not self.tree:
            return self.codes[0](sub_cell_index(cell, self.scale, self.scale))
        out = 0
        for k, code in enumerate(self.codes):
            out = out + code(sub_cell_index(cell, 2 ** (k + 1), self.scale))
        return out

    def forward(
        self, points: Tensor, vdf: Tensor, mode: Tensor, batch: Tensor, res: int, batch_size: int
    ) -> SparseTensor:
        fine = res * self.scale
        verts = points[:, None].double() + vdf.reshape(-1, 3, 3).double()
        real = torch.ones(verts.shape[:2], dtype=torch.bool, device=points.device)
        real[:, 2] = ~torch.isin(mode.long(), torch.tensor(PSEUDO_THIRD_MODES, device=mode.device))
        v, b = verts[real], batch[:, None].expand(-1, 3)[real]
        cells = voxelize_tensor(v, fine)
        # the distinct fine cells with their vertices' mean sub-voxel offset
        off = to_offset_tensor(v, cells, fine).to(points.dtype)
        cell, _ = scatter_pool(b, cells, off, fine, batch_size, "mean")
        feats = self._code(cell.coords[:, 1:]) + self.offset(cell.feats)
        parent = cell.coords[:, 1:] // self.scale
        return scatter_pool(cell.coords[:, 0], parent, feats, res, batch_size, "sum")[0]


def fourier_codes(scale: int, channels: int) -> Tensor:
    """``[scale^3, channels]`` unit-norm codes of the fine sub-cells of a pooling voxel: the
    cos and sin of ``2 pi f . u`` at the sub-cell centre ``u`` in [0, 1)^3, for the
    ``channels / 2`` lowest integer frequencies ``f`` (one of each +-f pair).

    Why smooth codes: a flow learns the conditional mean of the latent first, and a point
    cloud leaves open which sub-cell of a surface holds a vertex. The mean of random codes
    decodes to nothing; the mean of Fourier codes is a low-pass density around the likely
    positions, which the matched filter reads back as vertices near them."""
    if channels % 2:
        raise ValueError(f"fourier codes need an even channel count, got {channels}")
    r = int(math.ceil((channels / 2) ** (1 / 3))) + 1
    axis = torch.arange(-r, r + 1)
    f = torch.stack(torch.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    first = torch.where(f[:, 0] != 0, f[:, 0], torch.where(f[:, 1] != 0, f[:, 1], f[:, 2]))
    f = f[first > 0]  # one of each +-f pair, no f = 0
    norm = f.double().norm(dim=1)
    order = sorted(range(len(f)), key=lambda i: (float(norm[i]), f[i].tolist()))
    f = f[torch.tensor(order[: channels // 2])].double()
    idx = torch.arange(scale, dtype=torch.float64)
    u = torch.stack(torch.meshgrid(idx, idx, idx, indexing="ij"), -1).reshape(-1, 3)
    phase = 2 * math.pi * ((u + 0.5) / scale) @ f.T
    codes = torch.cat([phase.cos(), phase.sin()], 1) * math.sqrt(2.0 / channels)
    return codes.float()


def sub_cell_index(cells: Tensor, s: int, scale: int) -> Tensor:
    """Flat index in ``[0, s^3)`` of the sub-cell (``s`` per axis) holding each fine cell
    ``cells [N,3]`` inside its pooling voxel of ``scale`` fine cells per axis."""
    local = cells // (scale // s) % s
    return (local[:, 0] * s + local[:, 1]) * s + local[:, 2]


def vdf_features(vdf: Tensor, offset: Tensor, res: int) -> tuple[Tensor, Tensor]:
    """Unit directions [N,9] and the three vertex positions [N,3,3] of the VDF.

    Positions are ``offset + displacement`` in half-voxels of the pooling grid, clipped at
    `VDF_REACH` and divided by it. Works for both stores: a unit VDF (the release's default)
    gives directions, a raw one (``sample.normalize_vdf: false``, the first LATO's) also the
    vertices themselves."""
    d = vdf.reshape(-1, 3, 3)
    unit = d / d.norm(dim=-1, keepdim=True).clamp(min=1e-8)
    verts = (offset[:, None] + d * (2.0 * res)).clamp(-VDF_REACH, VDF_REACH) / VDF_REACH
    return unit.reshape(-1, 9), verts


class ResBlock(nn.Module):
    """Pre-norm residual block of two submanifold 3^3 convs."""

    def __init__(self, channels: int, backend: str = "torch") -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(channels)
        self.conv1 = SubMConv3d(channels, channels, backend=backend)
        self.norm2 = nn.LayerNorm(channels)
        self.conv2 = _zero_(SubMConv3d(channels, channels, backend=backend))
        self.act = nn.SiLU()

    def forward(self, x: SparseTensor) -> SparseTensor:
        h = self.conv1(x.replace(self.act(self.norm1(x.feats))))
        h = self.conv2(h.replace(self.act(self.norm2(h.feats))))
        return x.replace(x.feats + h.feats)


class DownBlock(nn.Module):
    """Strided x2 conv to the parent voxels, then ``blocks`` residual blocks."""

    def __init__(self, c_in: int, c_out: int, blocks: int, backend: str = "torch") -> None:
        super().__init__()
        self.norm = nn.LayerNorm(c_in)
        self.down = SparseDownConv3d(c_in, c_out, backend=backend)
        self.blocks = nn.Sequential(*(ResBlock(c_out, backend) for _ in range(blocks)))

    def forward(self, x: SparseTensor) -> SparseTensor:
        return self.blocks(self.down(x.replace(nn.functional.silu(self.norm(x.feats)))))


class TransformerBlock(nn.Module):
    """Pre-norm self-attention + MLP over the voxels of each sample (or each window)."""

    def __init__(
        self, dim: int, heads: int, mlp_ratio: float, window: int | None, shift: int = 0
    ) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(dim)
        self.attn = SparseSelfAttention(dim, heads, window=window, shift=shift)
        self.norm2 = nn.LayerNorm(dim)
        self.mlp = MLP(dim, int(dim * mlp_ratio))
        # identity at init: a random attention branch adds each sample's mean token to every
        # voxel and drowns the per-voxel content (the latent prune head then learns nothing)
        _zero_(self.attn.proj)
        _zero_(self.mlp.fc2)

    def forward(self, x: SparseTensor) -> SparseTensor:
        x = x.replace(x.feats + self.attn(x.replace(self.norm1(x.feats))).feats)
        return x.replace(x.feats + self.mlp(self.norm2(x.feats)))


def transformer(
    n: int, dim: int, heads: int, mlp_ratio: float, window: int | None
) -> nn.Sequential:
    """``n`` blocks; windowed ones alternate unshifted / half-shifted windows (Swin style) so
    information crosses window borders."""
    return nn.Sequential(
        *(
            TransformerBlock(
                dim, heads, mlp_ratio, window, (window // 2) * (k % 2) if window else 0
            )
            for k in range(n)
        )
    )


class CrossBlock(nn.Module):
    """Pre-norm cross-attention from the surviving voxels to their sample's latent tokens."""

    def __init__(self, dim: int, context_dim: int, heads: int) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(dim)
        self.attn = SparseCrossAttention(dim, heads, context_dim=context_dim)
        _zero_(self.attn.proj)

    def forward(self, x: SparseTensor, context: SparseTensor) -> SparseTensor:
        return x.replace(x.feats + self.attn(x.replace(self.norm(x.feats)), context).feats)


class Head(nn.Module):
    """Norm, activation, linear: prune logits (1 channel) or offsets (3, then tanh)."""

    def __init__(self, dim: int, out: int) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(dim)
        self.mlp = MLP(dim, dim, out)

    def forward(self, x: SparseTensor) -> Tensor:
        return self.mlp(self.norm(x.feats))
