"""Vertex VAE (paper §3.1): VDF points -> sparse latent -> vertex voxels + sub-voxel offsets.

Encoder: PointNet with local pooling into the fine grid, strided residual blocks down to the
latent grid, a sparse transformer, a diagonal Gaussian per latent voxel. Decoder: a latent
transformer and a prune head, then per level subdivide x8 -> convs -> prune head -> keep ->
cross-attention to the latent; at the fine grid an offset head (tanh, half-voxel units).
Training passes `VertexTargets` (teacher forcing: exactly the true children survive);
inference keeps sigmoid >= threshold and at least the best child of every parent.

With ``decoder_points`` (the CPU default) every decoder level also reads the surface points
inside each voxel (`lato2.nn.cell_points`): the face-area points of the encoder's input in
training, the condition cloud at generation. The latent then only has to carry what the
surface does not show of the vertices, and a V-Flow that cannot predict more still decodes
onto the surface (docs/experiments.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from lato2.config.vvae import VVAEConfig
from lato2.data.vdf import CONDITION_MODE
from lato2.grid import from_offset
from lato2.nn.cell_points import CellCloud, CellPoints
from lato2.nn.io import register_model, with_args
from lato2.nn.posterior import INIT_LOGVAR
from lato2.sparse import SparseSubdivide, SparseTensor
from lato2.sparse.pool import scatter_onto
from lato2.sparse.tensor import find_keys, voxel_keys
from lato2.vvae.blocks import (
    CrossBlock,
    DownBlock,
    Head,
    LatentSkip,
    PointEncoder,
    PosEmbed,
    ResBlock,
    VertexPool,
    sub_cell_index,
    transformer,
)
from lato2.vvae.targets import VertexTargets

# initial matched-filter scale: a vertex's own code has squared norm ~1 (`VertexPool`), so a
# voxel holding one gains ~+4 on its logit, an empty one ~0 plus cross-talk
SKETCH_SCALE_INIT = 4.0


@dataclass
class Posterior:
    """Diagonal Gaussian per latent voxel: ``mu`` (SparseTensor) and ``logvar`` [N,C]."""

    mu: SparseTensor
    logvar: Tensor

    def sample(self) -> SparseTensor:
        eps = torch.randn_like(self.logvar)
        return self.mu.replace(self.mu.feats + eps * torch.exp(0.5 * self.logvar))


@dataclass
class Level:
    """One decoder level: candidate voxels, their prune logits, labels (with targets) and
    which of them survived."""

    res: int
    coords: Tensor
    logits: Tensor
    labels: Tensor | None
    keep: Tensor


@dataclass
class Decoded:
    levels: list[Level]
    coords: Tensor  # [M,4] surviving fine voxels (batch, x, y, z)
    offsets: Tensor  # [M,3] sub-voxel offsets in half-voxel units (zeros without the head)
    batch_size: int


@dataclass
class VVAEOutput:
    posterior: Posterior
    decoded: Decoded


class UpLevel(nn.Module):
    """res -> 2 res: subdivide, position, convs, prune head; then (after pruning, by the
    caller) cross-attention to the latent."""

    def __init__(
        self,
        c_in: int,
        c_out: int,
        blocks: int,
        ctx: int,
        heads: int,
        be: str,
        skip: LatentSkip | None,
        hint: CellPoints | None = None,
    ) -> None:
        super().__init__()
        self.subdivide = SparseSubdivide(c_in, c_out)
        self.pos = PosEmbed(c_out)
        self.skip = skip
        self.blocks = nn.Sequential(*(ResBlock(c_out, be) for _ in range(blocks)))
        self.head = Head(c_out, 1)
        self.cross = CrossBlock(c_out, ctx, math.gcd(c_out, heads))
        self.hint = hint

    def forward(
        self,
        x: SparseTensor,
        tokens: SparseTensor,
        ancestor: Tensor,
        cloud: CellCloud | None = None,
    ) -> tuple[SparseTensor, Tensor, Tensor]:
        """Children of ``x``, their prune logits and their ancestor rows in ``tokens`` (the
        latent tokens the skip reads); with a ``hint``, each child also reads the surface
        points of ``cloud`` inside it."""
        x = self.pos(self.subdivide(x))
        if self.hint is not None:  # `VVAE.decode` has checked that the cloud is given
            x = x.replace(x.feats + self.hint(x, cloud).to(x.feats.dtype))
        ancestor = ancestor.repeat_interleave(8)
        if self.skip is not None:
            x = self.skip(x, tokens.feats, ancestor)
        x = self.blocks(x)
        return x, self.head(x).squeeze(1), ancestor


def level_count(c: VVAEConfig, fine_res: int, latent_res: int) -> int:
    """The decoder's subdivision levels, latent_res * 2^k = fine_res, with the per-level
    lists of ``c`` checked to have one entry per level plus the latent."""
    steps = int(round(math.log2(fine_res / latent_res))) if latent_res > 0 else -1
    if steps < 0 or latent_res * 2**steps != fine_res:
        raise ValueError(f"fine_res {fine_res} must be latent_res {latent_res} times 2^k")
    for key in ("focal_level_weights", "prune_thresholds"):
        n = len(getattr(c, key))
        if n and n != steps + 1:
            raise ValueError(f"{key} needs {steps + 1} entries (latent + {steps} levels), got {n}")
    return steps


def vertex_pool(c: VVAEConfig, ratio: int) -> VertexPool | None:
    """The pool that sums a code per fine vertex cell into its latent cell (``vertex_pool``)."""
    if not c.vertex_pool:
        return None
    return VertexPool(c.latent_channels, ratio, c.sketch_tree, c.sketch_codes == "fourier")


def sketch_scale(c: VVAEConfig, steps: int) -> nn.Parameter | None:
    """Per level, the scale of the matched-filter logit that reads the pool's sketch back.
    Without the tree code the init shrinks with the number of fine codes a level's voxel
    sums: a coarse voxel's count is large, and its cross-talk too."""
    if not c.sketch_readout:
        return None
    shrink = 1.0 if c.sketch_tree else 8.0 ** (torch.arange(steps) + 1.0 - steps)
    return nn.Parameter(SKETCH_SCALE_INIT * torch.ones(steps) * shrink)


def posterior_head(c: VVAEConfig) -> nn.Linear:
    """width -> (mu, logvar) per latent voxel, starting with little posterior noise (std
    e^-3, `INIT_LOGVAR`); with the vertex pool, mu starts at zero so that the latent starts
    as the pool's sketch and the encoder adds to it."""
    head = nn.Linear(c.width, 2 * c.latent_channels)
    with torch.no_grad():
        head.weight[c.latent_channels :].zero_()
        head.bias[c.latent_channels :].fill_(INIT_LOGVAR)
        if c.vertex_pool:
            head.weight[: c.latent_channels].zero_()
            head.bias[: c.latent_channels].zero_()
    return head


def up_levels(c: VVAEConfig, steps: int) -> nn.ModuleList:
    """The decoder's levels, coarsest first: ``dec_channels(k + 1) -> dec_channels(k)``."""

    def skip(k: int) -> LatentSkip | None:
        return (
            LatentSkip(c.width, c.dec_channels(k), scale=2 ** (steps - k))
            if c.latent_skip
            else None
        )

    return nn.ModuleList(
        UpLevel(
            c.dec_channels(k + 1),
            c.dec_channels(k),
            c.dec_blocks,
            c.width,
            c.cross_heads,
            c.backend,
            skip(k),
            CellPoints(c.point_width, c.dec_channels(k)) if c.decoder_points else None,
        )  # fmt: skip
        for k in reversed(range(steps))
    )


@register_model
class VVAE(nn.Module):
    def __init__(
        self, config: VVAEConfig | None = None, fine_res: int = 128, latent_res: int = 16
    ) -> None:
        super().__init__()
        c = self.config = config if config is not None else VVAEConfig()
        steps = level_count(c, fine_res, latent_res)
        self.fine_res, self.latent_res, self.steps = fine_res, latent_res, steps
        window = c.window if c.attention == "window" else None
        down = c.vdf_downsample and steps > 0  # points pool on the fine grid, convs go down
        self.pool_res = fine_res if down else latent_res
        enc_top = c.enc_channels(steps)
        # encoder: points -> cells -> (strided convs ->) latent cells -> transformer -> Gaussian
        first = c.enc_channels(0) if down else enc_top
        self.point_net = PointEncoder(c.point_width, first, detail=0 if down else steps)
        self.vertex_pool = vertex_pool(c, fine_res // latent_res)
        self.sketch_scale = sketch_scale(c, steps)
        self.downs = nn.Sequential(
            *(
                DownBlock(c.enc_channels(k - 1), c.enc_channels(k), c.enc_blocks, c.backend)
                for k in range(1, steps + 1)
                if down
            )
        )
        self.enc_in_norm = nn.LayerNorm(enc_top)  # conv features are ~0.1: match the PosEmbed
        self.to_width = nn.Linear(enc_top, c.width)
        self.no_points = nn.Parameter(torch.zeros(c.width))  # support cells without points
        self.enc_pos = PosEmbed(c.width)
        self.encoder = transformer(c.enc_depth, c.width, c.heads, c.mlp_ratio, window)
        self.enc_norm = nn.LayerNorm(c.width)
        self.to_latent = posterior_head(c)
        # decoder: latent -> transformer -> prune head, then per level subdivide and prune
        self.from_latent = nn.Linear(c.latent_channels, c.width)
        self.dec_pos = PosEmbed(c.width)
        self.decoder = transformer(c.dec_depth, c.width, c.heads, c.mlp_ratio, window)
        self.dec_norm = nn.LayerNorm(c.width)
        self.latent_head = Head(c.width, 1)
        # the skip reads the latent token before the decoder's transformer, so the decoder's
        # attention cannot blur the per-cell code
        self.skip_norm = nn.LayerNorm(c.width)
        self.to_levels = nn.Linear(c.width, c.dec_channels(steps))
        self.ups = up_levels(c, steps)
        self.offset_head = Head(c.dec_channels(0), 3) if c.offset_head else None
        prior_logit = math.log(c.prune_prior / (1.0 - c.prune_prior))
        for head in (self.latent_head, *(up.head for up in self.ups)):
            nn.init.constant_(head.mlp.fc2.bias, prior_logit)
        self.hint = CellPoints(c.point_width, c.width) if c.decoder_points else None

    # ------------------------------------------------------------------ encoder
    def encode(
        self,
        points: Tensor,
        normals: Tensor,
        vdf: Tensor,
        points_batch: Tensor,
        batch_size: int,
        support: Tensor | None = None,
        vdf_mode: Tensor | None = None,
    ) -> Posterior:
        """Posterior on the latent voxels. ``support`` [M,4] (the store's coarse_coords with
        their batch index) is required when ``latent_support == "store"``, ``vdf_mode`` [P]
        (each point's sampling mode) when ``vertex_pool`` is on."""
        x = self.point_net(points, normals, vdf, points_batch, self.pool_res, batch_size)
        x = self.downs(x)
        x = x.replace(self.to_width(self.enc_in_norm(x.feats)))
        if self.config.latent_support == "store":
            if support is None:
                raise ValueError("latent_support='store' needs the support (coarse_coords)")
            x = self._on_support(x, support)
        h = self.encoder(self.enc_pos(x))
        mu, logvar = self.to_latent(self.enc_norm(h.feats)).chunk(2, dim=1)
        if self.vertex_pool is not None:
            if vdf_mode is None:
                raise ValueError("vertex_pool needs vdf_mode (the store's per-point 'mode')")
            v = self.vertex_pool(points, vdf, vdf_mode, points_batch, self.latent_res, batch_size)
            mu = mu + scatter_onto(h, v)
        return Posterior(h.replace(mu), logvar)

    def _on_support(self, x: SparseTensor, support: Tensor) -> SparseTensor:
        """Re-seat ``x`` on the ``support`` voxels; cells without points get ``no_points``."""
        keys, order = torch.sort(voxel_keys(support, self.latent_res))
        if keys.numel() > 1 and bool((keys[1:] == keys[:-1]).any()):
            raise ValueError("latent support has duplicate voxels")
        pos, hit = find_keys(keys, voxel_keys(x.coords, self.latent_res))
        if keys.numel() == 0 or not bool(hit.all()):
            raise ValueError("points fall in latent voxels outside the support (coarse_coords)")
        # in x's dtype: under bf16 autocast the projected feats are bf16, the parameter fp32
        fill = self.no_points.to(x.feats.dtype).expand(keys.numel(), -1)
        feats = fill.index_put((pos,), x.feats)
        coords = support[order].to(x.coords.dtype)
        return SparseTensor(coords, feats, self.latent_res, x.batch_size)

    # ------------------------------------------------------------------ decoder
    def decode(
        self,
        z: SparseTensor,
        targets: VertexTargets | None = None,
        num_vertices: int | None = None,
        cloud: CellCloud | None = None,
    ) -> Decoded:
        """Vertex voxels of latent ``z``; with ``targets``, teacher forcing. ``num_vertices``:
        count control at decoding (`_count_keep`), each sample's ``num_vertices`` most
        probable fine voxels instead of the thresholds' choice. ``cloud``: the surface
        points a ``decoder_points`` decoder reads at every level (the condition's, at
        generation; `surface_cloud` of the encoder's inputs, in training)."""
        tokens = self.from_latent(z.feats)
        if self.hint is not None:
            if cloud is None:
                raise ValueError("this decoder reads the surface points (decoder_points)")
            tokens = tokens + self.hint(z, cloud).to(tokens.dtype)
        h = self.decoder(self.dec_pos(z.replace(tokens)))
        ctx = h.replace(self.dec_norm(h.feats))
        skip = z.replace(self.skip_norm(tokens))
        logits = self.latent_head(ctx).squeeze(1)
        levels = [self._level(ctx, logits, targets, 0, num_vertices)]
        keep = levels[-1].keep
        x = ctx.replace(self.to_levels(ctx.feats)).prune(keep)
        ancestor = torch.nonzero(keep).flatten()  # its latent token row (in ctx and skip)
        for k, up in enumerate(self.ups):
            x, logits, ancestor = up(x, skip, ancestor, cloud)
            if self.sketch_scale is not None:
                logits = logits + self._sketch_logits(k, x.coords, z.feats, ancestor)
            levels.append(self._level(x, logits, targets, len(levels), num_vertices))
            keep = levels[-1].keep
            x, ancestor = up.cross(x.prune(keep), ctx), ancestor[keep]
        if self.offset_head is None:
            offsets = x.feats.new_zeros(x.num_voxels, 3)
        else:
            offsets = torch.tanh(self.offset_head(x))
        return Decoded(levels, x.coords, offsets, z.batch_size)

    def _sketch_logits(self, k: int, coords: Tensor, z: Tensor, ancestor: Tensor) -> Tensor:
        """The `VertexPool` code, read back as a matched filter: at decoder level ``k`` (0 =
        the first subdivision) a voxel's logit gains ``scale_k <R[q], z>``, where ``R[q]``
        is the pool's code of the voxel's sub-cell at that level and ``z`` its ancestor
        latent. For a latent that is the pool's sum of codes this is, at init, the count of
        vertices in the voxel plus cross-talk, so the fine levels start from a working
        read-out instead of learning one per sub-cell from a few samples a step."""
        assert self.vertex_pool is not None and self.sketch_scale is not None
        s = 2 ** (k + 1)
        idx = sub_cell_index(coords[:, 1:], s, s)
        read = self.vertex_pool.level_codes(k).index_select(0, idx) * z.index_select(0, ancestor)
        return self.sketch_scale[k] * read.sum(1)

    def _level(
        self,
        x: SparseTensor,
        logits: Tensor,
        targets: VertexTargets | None,
        index: int,
        count: int | None = None,
    ) -> Level:
        labels = targets.labels(x.coords, x.res) if targets is not None else None
        if labels is not None:
            keep = labels
        else:
            keep = torch.sigmoid(logits) >= self.config.threshold(index)
            keep = _force_best(keep, logits, x, per_parent=index > 0)
            if count is not None:
                keep = _count_keep(keep, logits, x, count, index == len(self.ups))
        return Level(x.res, x.coords, logits, labels, keep)

    def with_thresholds(self, thresholds: tuple[float, ...]) -> VVAE:
        """A copy with per-level prune thresholds and the same weights (saved models keep
        their constructor config, so calibrated thresholds must live in a new config)."""
        cfg = self.config.model_copy(update={"prune_thresholds": tuple(thresholds)})
        return with_args(self, config=VVAEConfig.model_validate(cfg.model_dump()))

    # ------------------------------------------------------------------ both
    def forward(
        self,
        targets: VertexTargets | None = None,
        num_vertices: int | None = None,
        **inputs: Any,
    ) -> VVAEOutput:
        """Encode ``inputs`` (`encode`'s arguments, as `lato2.vvae.batch.model_inputs` gives
        them), sample (the mean in eval mode), decode (teacher-forced on ``targets``; with
        ``num_vertices``, count control, as generation decodes)."""
        post = self.encode(**inputs)
        z = post.sample() if self.training else post.mu
        cloud = surface_cloud(inputs) if self.hint is not None else None
        return VVAEOutput(post, self.decode(z, targets, num_vertices, cloud))


def surface_cloud(inputs: dict[str, Any]) -> CellCloud:
    """The decoder's surface points among the encoder's inputs: those sampled by face area,
    the condition pool a generated mesh's cloud is drawn like (`lato2.vflow.data`), never
    the edge-mode points, which lie on the true edges."""
    mode = inputs.get("vdf_mode")
    if mode is None:
        raise ValueError("decoder_points needs vdf_mode (the store's per-point 'mode')")
    keep = mode == CONDITION_MODE
    if not bool(keep.any()):
        keep = torch.ones_like(keep)
    return CellCloud(inputs["points"][keep], inputs["normals"][keep], inputs["points_batch"][keep])


def _force_best(keep: Tensor, logits: Tensor, x: SparseTensor, per_parent: bool) -> Tensor:
    """At least one survivor per parent (children come in parent-major groups of 8), or per
    sample at the latent level, so decoding never loses a whole region or mesh."""
    keep = keep.clone()
    if per_parent:
        groups = keep.view(-1, 8)
        best = logits.view(-1, 8).argmax(dim=1)
        groups[torch.arange(groups.shape[0], device=keep.device), best] = True
        return keep
    layout = x.layout.tolist()
    for b in range(x.batch_size):
        lo, hi = layout[b], layout[b + 1]
        if hi > lo and not bool(keep[lo:hi].any()):
            keep[lo + int(logits[lo:hi].argmax())] = True
    return keep


def _count_keep(keep: Tensor, logits: Tensor, x: SparseTensor, count: int, final: bool) -> Tensor:
    """Vertex-count control at decoding: per sample, the final level keeps exactly its
    ``count`` most probable voxels (all, if it has fewer), and every earlier level keeps at
    least its ``count`` most probable besides the thresholds' choice, so that the final one
    has candidates enough. The V-Flow's count embedding alone does not set the count at CPU
    scale (docs/experiments.md); which voxels survive is still the model's."""
    keep = torch.zeros_like(keep) if final else keep.clone()
    for b in range(x.batch_size):
        rows = torch.nonzero(x.coords[:, 0] == b).flatten()
        k = min(int(count), rows.numel())
        keep[rows[torch.topk(logits[rows], k).indices]] = True
    return keep


def decoded_vertices(decoded: Decoded, fine_res: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per sample: fine cells int64 [n,3] and vertex positions [n,3] (centre + offset)."""
    coords = decoded.coords.detach().cpu().numpy().astype(np.int64)
    offsets = decoded.offsets.detach().float().cpu().numpy()
    out = []
    for b in range(decoded.batch_size):
        m = coords[:, 0] == b
        cells = coords[m, 1:]
        out.append((cells, from_offset(cells, offsets[m], fine_res)))
    return out
