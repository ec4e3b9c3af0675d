"""Topology flow (paper §3.2): the velocity v(z_t, t, V, c_g) over per-vertex topology latents.

One token per realized vertex: a linear projection of its noisy latent plus a Fourier
embedding of its binned position, with 3D RoPE on the binned coordinates in self-attention.
There is deliberately no vertex-index embedding (the authors' release has one): without it the
velocity is permutation-equivariant, so the sampled topology cannot depend on vertex order.
Each `FlowBlock` is adaLN-Zero on the timestep embedding, self-attention over the mesh's valid
vertices (QK-RMSNorm, the paper's fix for vertex sets of widely varying size), cross-attention
to the geometric context c_g (`GeoContext` over the coarse occupancy S), then an MLP.

With ``parametrisation: sketch`` (CPU scale, not in the paper) the output is not v: a pair
head scores each vertex's K nearest candidates, their sigmoid weights go through the T-VAE's
offset-sketch basis to a clean latent ``z0`` (`lato2.tflow.basis`), and ``v = (z_t - z0) / t``,
the velocity of the straight path through ``z_t`` and ``z0``. The Euler sampler's last step
then lands exactly on a latent the decoder was trained on.

A sample whose c_g is dropped (``drop_cg``, no ``occupancy``, or ``config.cg`` off) attends to
one learned null token instead, so the flow also runs without geometry (editing). The output
layer is zero-initialised (TRELLIS): a fresh model predicts v = 0. Time follows
`lato2.flow`: ``z_t = (1 - t) z + t eps``, t in [0, 1], t = 0 is data.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lato2.config.tflow import TFlowConfig
from lato2.nn.cross import null_context
from lato2.nn.flow_block import FlowBlock
from lato2.nn.io import register_model
from lato2.nn.layers import Rope3D, zero_init
from lato2.nn.masks import AttnMask, KeyPaddingMask, NeighbourMask
from lato2.nn.timestep import TimestepEmbed
from lato2.nn.token_share import token_mean
from lato2.nn.vertex_embed import VertexEmbed, dequantize, quantize
from lato2.tflow.basis import LatentBasis
from lato2.tflow.context import GeoContext
from lato2.tflow.pair_geometry import num_pair_features
from lato2.tflow.pair_head import PairHead, PairPool

PRIOR_LOGIT = -2.5  # about 5 true neighbours among 64 candidates: a fresh head predicts that
T_MIN = 1e-3  # v = (z_t - z0) / max(t, T_MIN): the sampler never asks at t = 0
READOUT_FEATURES = 2  # zt_readout: a candidate's weight in z_t, and t
SELF_FEATURES = 1  # self_condition: the previous guess of a candidate's weight


@dataclass(frozen=True)
class FlowOutput:
    v: Tensor  # [B,N,L] velocity (0 on padding)
    z0: Tensor | None = None  # sketch: [B,N,L] the predicted clean (normalised) latent
    logits: Tensor | None = None  # sketch: [B,N,K] candidate-pair logits


@register_model
class TFlow(nn.Module):
    def __init__(self, config: TFlowConfig | None = None) -> None:
        super().__init__()
        c = self.config = config if config is not None else TFlowConfig()
        self.z_in = nn.Linear(c.latent_dim, c.width)
        self.pos_embed = VertexEmbed(c.bins, c.fourier_width, c.width)
        self.rope = Rope3D(c.width // c.heads, c.rope_base) if c.rope else None
        self.t_embed = TimestepEmbed(c.width, c.time_freq_dim)
        self.geo = GeoContext(c.cg_res, c.cg_channels, c.cg_tokens_res, c.width) if c.cg else None
        self.null = nn.Parameter(torch.randn(1, 1, c.width) * 0.02)
        self.pooled = (
            nn.Sequential(nn.Linear(c.width, c.width), nn.SiLU(), nn.Linear(c.width, c.width))
            if c.centre_tokens
            else None
        )
        self.blocks = nn.ModuleList(
            FlowBlock(c.width, c.heads, c.width, c.width, c.mlp_ratio, c.qk_norm, c.qk_logit_scale)
            for _ in range(c.depth)
        )
        self.evidence: PairPool | None = None
        if c.parametrisation == "sketch":
            nf = num_pair_features(c.pair_features) + (READOUT_FEATURES if c.zt_readout else 0)
            nf += SELF_FEATURES if c.self_condition else 0
            self.pair_head = PairHead(c.width, c.edge_hidden, c.edge_depth, PRIOR_LOGIT, nf)
            pooled = c.zt_readout or c.self_condition
            self.evidence = PairPool(nf, c.width) if pooled else None
        else:
            self.out = zero_init(nn.Linear(c.width, c.latent_dim))

    def forward(
        self,
        z_t: Tensor,
        t: Tensor,
        coords: Tensor,
        valid: Tensor,
        occupancy: Tensor | None = None,
        drop_cg: Tensor | None = None,
        basis: LatentBasis | None = None,
        details: bool = False,
        guess: Tensor | None = None,
    ) -> Tensor | FlowOutput:
        """Velocity ``[B,N,L]`` (0 on padding rows) of ``z_t [B,N,L]`` at times ``t [B]``, for
        vertices ``coords [B,N,3]`` in [-0.5, 0.5] with ``valid [B,N]`` marking real rows.
        ``occupancy``: dense ``[B,1,R,R,R]`` (R = ``cg_res``, see `occupancy_grid`);
        ``drop_cg [B]`` bool: these samples see the null token instead of c_g. ``basis``:
        the batch's `LatentBasis` (sketch parametrisation only). ``details``: the whole
        `FlowOutput` (the loss needs the clean latent and the pair logits). ``guess
        [B,N,K]``: with ``self_condition``, the previous guess of each candidate's weight
        (None: no guess yet, read as 0)."""
        c = self.config
        self._check(z_t, t, coords, valid, occupancy, drop_cg, basis)
        pad = ~valid[..., None]  # padding rows never reach a valid one, whatever they hold
        ij = quantize(coords.masked_fill(pad, 0.0), c.bins)
        x = self.z_in(z_t.masked_fill(pad, 0.0)) + self.pos_embed(ij)
        feats = None
        if basis is not None:
            feats = basis.feats.float()
            if c.zt_readout:  # the sample's current choices, per pair
                r = basis.readout(z_t, t)
                tt = t.to(r.dtype)[:, None, None].expand_as(r)
                feats = torch.cat([feats, r[..., None], tt[..., None]], -1)
            if c.self_condition:  # the flow's previous guess, per pair
                g = torch.zeros_like(feats[..., 0]) if guess is None else guess.float()
                feats = torch.cat([feats, (g * basis.ok)[..., None]], -1)
            if self.evidence is not None:  # ... and pooled per token
                x = x + self.evidence(feats, basis.ok).to(x.dtype)
        cond = self.t_embed(t)
        if self.pooled is not None:  # the mesh-level part goes to the condition, not the tokens
            mean = token_mean(x, valid)
            cond, x = cond + self.pooled(mean[:, 0]), (x - mean).masked_fill(pad, 0.0)
        ctx, ctx_mask = self.context(occupancy, drop_cg, x.shape[0])
        if c.attention == "knn":
            mask: AttnMask | None = NeighbourMask.knn(dequantize(ij, c.bins), valid, c.attn_k)
        else:
            mask = None if bool(valid.all()) else KeyPaddingMask(valid)
        cs = self.rope.angles(ij) if self.rope is not None else None
        for blk in self.blocks:
            x = blk(x, cond, ctx, mask, ctx_mask, cs, c.dense_mask_max_n)
            if self.pooled is not None:
                x = (x - token_mean(x, valid)).masked_fill(pad, 0.0)
        x = F.layer_norm(x, x.shape[-1:])
        if basis is None:
            out = FlowOutput(self.out(x).masked_fill(pad, 0.0))
        else:
            logits = self.pair_head(x, basis.nbr, feats, basis.ok)
            z0 = basis.latent(torch.sigmoid(logits) * basis.ok).masked_fill(pad, 0.0)
            v = (z_t - z0) / t.clamp_min(T_MIN)[:, None, None].to(z_t.dtype)
            out = FlowOutput(v.masked_fill(pad, 0.0), z0, logits)
        return out if details else out.v

    def context(
        self, occupancy: Tensor | None, drop_cg: Tensor | None, batch: int
    ) -> tuple[Tensor, KeyPaddingMask | None]:
        """Context tokens ``[B,1+T,D]`` and their mask: row 0 is the null token, visible only
        to dropped samples, which see nothing else; the others see only the c_g tokens."""
        if self.geo is None or occupancy is None or (drop_cg is not None and bool(drop_cg.all())):
            return null_context(self.null, None, drop_cg, batch)
        return null_context(self.null, self.geo(occupancy), drop_cg, batch)

    def _check(
        self,
        z_t: Tensor,
        t: Tensor,
        coords: Tensor,
        valid: Tensor,
        occupancy: Tensor | None,
        drop_cg: Tensor | None,
        basis: LatentBasis | None = None,
    ) -> None:
        c = self.config
        if (basis is not None) != (c.parametrisation == "sketch"):
            raise ValueError("a LatentBasis is given exactly when parametrisation is 'sketch'")
        if valid.dim() != 2 or valid.dtype != torch.bool:
            raise ValueError("valid must be a [B,N] bool tensor")
        b, n = valid.shape
        if z_t.shape != (b, n, c.latent_dim):
            raise ValueError(
                f"z_t {tuple(z_t.shape)} is not [B,N,latent_dim] = {(b, n, c.latent_dim)}"
            )
        if coords.shape != (b, n, 3):
            raise ValueError(f"coords {tuple(coords.shape)} is not [B,N,3] = {(b, n, 3)}")
        if t.shape != (b,):
            raise ValueError(f"t {tuple(t.shape)} is not [B] = {(b,)}")
        r = c.cg_res
        if occupancy is not None and occupancy.shape != (b, 1, r, r, r):
            raise ValueError(
                f"occupancy {tuple(occupancy.shape)} is not [B,1,R,R,R], R = cg_res = {r}"
            )
        if drop_cg is not None and (drop_cg.shape != (b,) or drop_cg.dtype != torch.bool):
            raise ValueError("drop_cg must be a [B] bool tensor")
        if basis is not None and basis.atoms.shape[:2] + basis.atoms.shape[3:] != (
            b, n, c.latent_dim,
        ):  # fmt: skip
            raise ValueError(f"basis atoms {tuple(basis.atoms.shape)} are not [B,N,K,latent_dim]")
