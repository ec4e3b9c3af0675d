"""Topology VAE (paper §3.1): mesh connectivity as per-vertex latents, decoded pairwise.

Encoder: vertex tokens, then blocks alternating an adjacency mask ``A ∪ I`` (eq. 4) with
full attention; the ground-truth edges enter *only* through that mask. Its output is a
per-vertex diagonal Gaussian (see `INIT_LOGVAR`). Decoder: z projected plus its
own vertex embedding, unmasked blocks, then the symmetric factorised edge head (eq. 5).
``deterministic=True`` is the Table 5 ablation: no encoder, edges from positions alone.
``offset_sketch=True`` (not in the paper) adds `OffsetSketch`: the latent mean gains a sketch
of each vertex's neighbour offsets and the edge logit its matched-filter readout.

Batches are padded (`TopoBatch`); attention above ``dense_mask_max_n`` vertices runs in
query chunks so memory stays bounded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor, nn

from lato2.config.tvae import TVAEConfig
from lato2.nn.io import register_model, with_args
from lato2.nn.layers import Block, Rope3D, RopeAngles
from lato2.nn.masks import AdjacencyMask, AttnMask, KeyPaddingMask
from lato2.nn.posterior import INIT_LOGVAR
from lato2.nn.vertex_embed import VertexEmbed, dequantize, quantize
from lato2.tvae.batch import TopoBatch, collate_meshes
from lato2.tvae.edge_head import EdgeHead
from lato2.tvae.offset_sketch import (
    SPACING_K,
    OffsetSketch,
    SketchFrame,
    SketchReadout,
    sketch_frame,
)
from lato2.tvae.pairs import PairScores, decode_all_pairs, decode_knn


@dataclass(frozen=True)
class TVAEOutput:
    h: Tensor  # [B,N,D] edge-head inputs (decoder states, + coordinates if configured)
    mu: Tensor | None  # [B,N,latent_dim] (None in deterministic mode)
    logvar: Tensor | None
    z: Tensor | None  # the latent the decoder saw
    logits: Tensor | None  # [M] edge logits of batch.pairs (None without candidates)
    readout: SketchReadout | None = None  # the offset sketch's pair term (flat rows b*N + i)


@register_model
class TVAE(nn.Module):
    def __init__(self, config: TVAEConfig | None = None) -> None:
        super().__init__()
        c = self.config = config if config is not None else TVAEConfig()
        self.rope = Rope3D(c.width // c.heads, c.rope_base) if c.rope else None

        def blocks(n: int) -> nn.ModuleList:
            return nn.ModuleList(Block(c.width, c.heads, c.mlp_ratio) for _ in range(n))

        self.sketch: OffsetSketch | None = None
        if not c.deterministic:
            self.enc_embed = VertexEmbed(c.bins, c.fourier_width, c.width)
            self.encoder = blocks(c.enc_depth)
            self.enc_norm = nn.LayerNorm(c.width)
            self.to_latent = nn.Linear(c.width, 2 * c.latent_dim)
            _init_posterior_(self.to_latent, c.latent_dim)
            if c.offset_sketch:
                self.sketch = OffsetSketch(
                    c.latent_dim, c.sketch_features, c.sketch_sigma, c.sketch_radius
                )
                with torch.no_grad():  # z starts as the sketch alone
                    self.to_latent.weight[: c.latent_dim].zero_()
            self.from_latent = nn.Linear(c.latent_dim, c.width)
        self.dec_embed = VertexEmbed(c.bins, c.fourier_width, c.width)
        self.decoder = blocks(c.dec_depth)
        self.dec_norm = nn.LayerNorm(c.width)
        self.edge_head = EdgeHead(
            c.width + (3 if c.edge_coord_scale else 0), c.edge_hidden, c.edge_depth, c.edge_rank
        )

    # ------------------------------------------------------------------ the model
    def _context(self, batch: TopoBatch) -> tuple[Tensor, AttnMask | None, RopeAngles | None]:
        ij = quantize(batch.coords, self.config.bins)
        full = None if bool(batch.valid.all()) else KeyPaddingMask(batch.valid)
        cs = self.rope.angles(ij) if self.rope is not None else None
        return ij, full, cs

    def encode(self, batch: TopoBatch, frame: SketchFrame | None = None) -> tuple[Tensor, Tensor]:
        """Posterior ``(mu, logvar)`` per vertex; even blocks see only ``A ∪ I``.
        ``frame``: the batch's `sketch_frame`, when the caller already has it."""
        if self.config.deterministic:
            raise RuntimeError("a deterministic T-VAE has no encoder")
        ij, full, cs = self._context(batch)
        adj = AdjacencyMask(batch.edges, batch.batch_size, batch.num_vertices)
        x, n_max = self.enc_embed(ij), self.config.dense_mask_max_n
        for k, blk in enumerate(self.encoder):
            x = blk(x, adj if k % 2 == 0 else full, cs, max_dense_n=n_max)
        mu, logvar = self.to_latent(self.enc_norm(x)).chunk(2, dim=-1)
        if self.sketch is not None:
            f = frame if frame is not None else self.sketch_frame(batch)
            mu = mu + self.sketch.encode(f, adj, n_max).to(mu.dtype)
        return mu, logvar

    def sketch_frame(self, batch: TopoBatch) -> SketchFrame:
        """Spacings and neighbours of the binned cell centres (in [-0.5, 0.5]): both ends of
        the offset sketch see the positions that the transformer sees."""
        c = self.config
        xq = 0.5 * dequantize(quantize(batch.coords, c.bins), c.bins)
        return sketch_frame(xq, batch.valid, SPACING_K, c.sketch_solve_k, c.dense_mask_max_n)

    def decode(self, z: Tensor | None, batch: TopoBatch) -> Tensor:
        """Edge-head inputs ``h [B,N,D]`` from latents (None in deterministic mode).

        With ``edge_coord_scale`` the binned coordinates (times the scale) are appended:
        ``A h_i + B h_j`` can then form ``w·(x_i - x_j)`` exactly and the ReLU MLP an L1
        distance, so "far apart means no edge" needs no learning through the LayerNorm'd
        states. At CPU scale this is what keeps far pairs out of all-pairs decoding.
        """
        ij, full, cs = self._context(batch)
        x = self.dec_embed(ij)
        if z is not None:
            x = x + self.from_latent(z)
        for blk in self.decoder:
            x = blk(x, full, cs, max_dense_n=self.config.dense_mask_max_n)
        x = self.dec_norm(x)
        if not self.config.edge_coord_scale:
            return x
        geo = dequantize(ij, self.config.bins) * (0.5 * self.config.edge_coord_scale)
        return torch.cat([x, geo.to(x.dtype)], dim=-1)

    def forward(
        self, batch: TopoBatch, sample: bool | None = None, generator: torch.Generator | None = None
    ) -> TVAEOutput:
        """Reparameterised z when ``sample`` (default: in training), the mean otherwise; edge
        logits of the batch's candidate pairs when it has them (so DDP sees the whole graph)."""
        mu = logvar = z = readout = None
        frame = self.sketch_frame(batch) if self.sketch is not None else None
        if not self.config.deterministic:
            mu, logvar = self.encode(batch, frame)
            z = mu
            if self.training if sample is None else sample:
                eps = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
                z = mu + (0.5 * logvar.clamp(-30.0, 20.0)).exp() * eps
        h = self.decode(z, batch)
        if self.sketch is not None and z is not None and frame is not None:
            readout = self.sketch.readout(z, frame)
        logits = None
        if batch.pairs is not None:
            logits = self.edge_head(h, batch.pairs)
            if readout is not None:
                n = batch.num_vertices
                b, i, j = batch.pairs.unbind(1)
                logits = logits + readout.pairs(b * n + i, b * n + j)
        return TVAEOutput(h, mu, logvar, z, logits, readout)

    # ------------------------------------------------------------------ inference
    INFERENCE_KNOBS = frozenset({"threshold", "pair_mode", "infer_knn_k", "chunk_size"})

    def with_inference(self, **updates: object) -> TVAE:
        """A copy with other decoding knobs (threshold, pair mode) and the same weights.

        Saved models record their constructor config, so a retuned threshold must live in a
        new model's config to reach the checkpoint."""
        bad = set(updates) - self.INFERENCE_KNOBS
        if bad:
            raise ValueError(f"not inference knobs (they change the weights): {sorted(bad)}")
        cfg = TVAEConfig.model_validate({**self.config.model_dump(), **updates})
        return with_args(self, config=cfg)

    @torch.no_grad()
    def reconstruct(self, vertices: np.ndarray | Tensor, edges: np.ndarray | Tensor) -> PairScores:
        """Encode one mesh's connectivity, decode it back (mean latent), per the config's
        ``pair_mode``, ``threshold`` and ``chunk_size``; kNN mode also reports recall."""
        v, e = _numpy(vertices), _numpy(edges)
        batch = collate_meshes([(v, e)]).to(next(self.parameters()).device)
        z = None
        if not self.config.deterministic:
            frame = self.sketch_frame(batch) if self.sketch is not None else None
            z = self.encode(batch, frame)[0][0]
        return self.decode_edges(v, z, true_edges=e)

    @torch.no_grad()
    def decode_edges(
        self,
        vertices: np.ndarray | Tensor,
        z: Tensor | None,
        true_edges: np.ndarray | Tensor | None = None,
    ) -> PairScores:
        """Edges of one mesh from its vertices ``[N,3]`` and a per-vertex latent ``z [N,L]``
        alone: no ground-truth edges, no encoder. This is how a flow's sampled latent becomes
        connectivity. ``z`` is None for a deterministic T-VAE. ``true_edges`` only lets kNN
        mode report its candidate recall."""
        c = self.config
        v = _numpy(vertices)
        device = next(self.parameters()).device
        empty = np.zeros((0, 2), np.int64)
        batch = collate_meshes([(v, empty)]).to(device)
        zb = None if z is None else z.to(device).reshape(1, len(v), -1)
        h = self.decode(zb, batch)[0]
        f = None
        if self.sketch is not None and zb is not None:
            f = self.sketch.readout(zb, self.sketch_frame(batch)).mesh(0, len(v))
        if c.pair_mode == "knn":
            e = None if true_edges is None else _numpy(true_edges)
            return decode_knn(
                self.edge_head, h, v, c.infer_knn_k, c.threshold, c.chunk_size, e, extra=f
            )
        return decode_all_pairs(self.edge_head, h, c.threshold, c.chunk_size, extra=f)


def _numpy(x: np.ndarray | Tensor) -> np.ndarray:
    return np.asarray(x.detach().cpu() if isinstance(x, Tensor) else x)


def _init_posterior_(layer: nn.Linear, latent_dim: int) -> None:
    """Small random mu weights, zero logvar weights with bias `INIT_LOGVAR`."""
    with torch.no_grad():
        nn.init.normal_(layer.weight[:latent_dim], std=0.02)
        layer.weight[latent_dim:].zero_()
        layer.bias[:latent_dim].zero_()
        layer.bias[latent_dim:].fill_(INIT_LOGVAR)
