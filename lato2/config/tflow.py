"""T-Flow sizes and knobs (paper §3.2 "Topology Flow Model"): the velocity network over
per-vertex topology latents, conditioned on the realized vertices and a coarse geometric
context c_g. Defaults are a small CPU model; `TFlowConfig.paper` gives TRELLIS-like sizes
(the paper gives none for the T-Flow)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from lato2.config.base import Section, check_transformer
from lato2.config.train import TrainConfig

_TFLOW_TRAIN = TrainConfig(
    lr=1e-3,
    batch_size=4,
    max_steps=2000,
    warmup_steps=50,
    min_lr_ratio=0.05,
    checkpoint_every=250,
    log_every=10,
)


class TFlowConfig(Section):
    width: int = Field(128, ge=8)  # transformer width
    heads: int = Field(4, ge=1)
    depth: int = Field(4, ge=1)  # blocks: adaLN-Zero, self-attention, cross-attention to c_g, MLP
    mlp_ratio: float = Field(4.0, gt=0)
    fourier_width: int = Field(48, ge=6)  # sinusoid features of the vertex position, multiple of 6
    bins: int = Field(1024, ge=2, le=65536)  # coordinate quantisation per axis, as the T-VAE's
    rope: bool = True  # 3D RoPE on the binned coordinates in self-attention
    rope_base: float = Field(10000.0, gt=1)
    # per-vertex topology latent: must equal tvae.latent_dim (the stage checks)
    latent_dim: int = Field(48, ge=1)
    qk_norm: bool = True  # the paper's RMSNorm on queries and keys
    # QK-norm's learned logit temperature, starting at this logit for an aligned query and
    # key (None: plain QK-norm, logits below sqrt(head_dim); docs/experiments.md ablates 10)
    qk_logit_scale: float | None = Field(None, gt=0)
    # self-attention over all vertices (the paper's), or over each vertex's attn_k nearest:
    # O(N k) instead of O(N^2), and a locality prior for connectivity
    attention: Literal["full", "knn"] = "full"
    attn_k: int = Field(32, ge=1)
    time_freq_dim: int = Field(256, ge=2)  # sinusoids of t*1000 before the timestep MLP
    # coarse geometric context c_g = 3DCNN(S) through cross-attention; off = null token only
    cg: bool = True
    cg_res: int = Field(16, ge=1)  # occupancy grid resolution (= grid.latent_res at run time)
    cg_channels: int = Field(32, ge=1)  # channels of the 3D CNN
    # strided convs bring the occupancy down to cg_tokens_res^3 cells, one token each
    cg_tokens_res: int = Field(8, ge=1)
    cg_dropout: float = Field(0.1, ge=0, le=1)  # P(c_g dropped for a training sample)
    dense_mask_max_n: int = Field(4096, ge=16)  # above this N, attention goes in query chunks
    num_threads: int = Field(1, ge=0)  # torch CPU threads in the stage; 0 = torch default
    # training data: meshes above max_vertices are left out of training (not of evaluation);
    # a batch item is a pack of meshes of similar size with at most token_budget padded
    # tokens (pack size x its largest mesh), so big and small meshes train equally well
    max_vertices: int = Field(1024, ge=2)
    token_budget: int = Field(2048, ge=2)
    # flow: the paper's rectified flow. regress: Table 6's deterministic predictor, the same
    # network mapping the vertices straight to the latent (input 0, t = 1, target z)
    objective: Literal["flow", "regress"] = "flow"
    # what the network outputs. velocity: v directly (the paper). sketch (CPU scale, not in
    # the paper): one logit per candidate pair (each vertex's K nearest, K = the T-VAE's
    # sketch_solve_k); the clean latent is those weights through the T-VAE's offset-sketch
    # basis (lato2/tflow/basis.py) and v = (z_t - z0) / t. Needs tvae.offset_sketch.
    parametrisation: Literal["velocity", "sketch"] = "velocity"
    # sketch: weight of the candidate pairs' BCE against the true neighbours, added to the
    # clean-latent MSE (the paper's velocity MSE times t^2)
    edge_weight: float = Field(1.0, ge=0)
    # sketch: candidates scored per vertex, its pair_k nearest (of the T-VAE's
    # sketch_solve_k); at the default scale the 32 nearest hold nearly all true edges
    pair_k: int = Field(32, ge=1)
    # sketch: the pair head's position-only features (lato2/tflow/pair_geometry.py): basic
    # (offset, length, rank, Gabriel count) or extended (+ mutual rank, shared neighbours,
    # PCA normals). The class default stays basic so that older checkpoints load as trained.
    pair_features: Literal["basic", "extended"] = "basic"
    edge_hidden: int = Field(128, ge=1)  # sketch: the pair head's MLP width
    # sketch: the pair head also reads each candidate's current weight in z_t (a least-squares
    # fit of its atoms, `LatentBasis.readout`), and each token the pooled readout of its
    # candidates, so the sample's own choices reach the decision. The class default stays
    # off so that older checkpoints load as trained.
    zt_readout: bool = False
    # sketch: self-conditioning (Bit Diffusion): the pair head and the tokens also read the
    # flow's previous guess of each candidate's weight; half the training batches feed it the
    # flow's own first pass at the same z_t, sampling the last step's guess, so the flow
    # learns to revise a guess in view of its neighbours' choices. Off: older checkpoints
    self_condition: bool = False
    # keep the residual stream centred per mesh (each block's output minus the mesh's mean
    # token) and hand the mean input token to the adaLN condition instead: attention then
    # cannot broadcast one pooled vector that swamps every token (docs/experiments.md)
    centre_tokens: bool = False
    # sketch: the sample is the basis of the last step's pair weights thresholded here
    # (0: the Euler end itself, soft weights); the decoder was trained on 0/1 neighbours
    sketch_threshold: float = Field(0.4, ge=0, lt=1)
    # sketch: face recovery sees the flow's own last-step pair weights, and those below this
    # are weak edges (topo.weak_edge_prob's role for the T-Flow's edges; lato2/tflow/
    # connect.py). None: the T-VAE decoder's probabilities and topo.weak_edge_prob. The
    # class default stays None so that older checkpoints decode as they were validated.
    face_weak_prob: float | None = Field(None, gt=0, lt=1)
    edge_depth: int = Field(2, ge=1)
    # training times: logit-normal(t_mean, t_std) (TRELLIS: 1, 1), or uniform
    t_distribution: Literal["logit_normal", "uniform"] = "logit_normal"
    t_mean: float = 0.0
    t_std: float = Field(1.0, gt=0)
    # sampler: Euler from t=1 to t=0 in `steps` steps, times rescaled by `rescale` (TRELLIS)
    steps: int = Field(24, ge=1)
    rescale: float = Field(1.0, gt=0)
    plot_meshes: int = Field(4, ge=0)  # val meshes in val_wireframes.png
    train: TrainConfig = _TFLOW_TRAIN

    @model_validator(mode="after")
    def _shapes(self) -> TFlowConfig:
        check_transformer(self.fourier_width, self.width, self.heads, self.rope)
        if self.qk_logit_scale is not None and not self.qk_norm:
            raise ValueError("qk_logit_scale is QK-norm's temperature: it needs qk_norm true")
        if self.parametrisation == "velocity" and self.width < self.latent_dim:
            raise ValueError(
                f"width ({self.width}) must be >= latent_dim ({self.latent_dim}): the velocity "
                "head Linear(width -> latent_dim) has rank width, so in the other latent "
                "directions every sample would stay its starting noise"
            )
        if self.time_freq_dim % 2:
            raise ValueError("time_freq_dim must be even (sin/cos pairs)")
        if self.token_budget < self.max_vertices:
            raise ValueError("token_budget must be >= max_vertices (one mesh fills a pack)")
        ratio = self.cg_res // self.cg_tokens_res
        if self.cg_res % self.cg_tokens_res or ratio & (ratio - 1):
            raise ValueError("cg_res / cg_tokens_res must be a power of two (stride-2 convs)")
        return self

    @classmethod
    def paper(cls, **overrides: object) -> TFlowConfig:
        """Paper scale: 1024 bins, Fourier width 768 and d_z = 16 as the paper's T-VAE, and a
        64^3 occupancy downsampled to 16^3 context tokens (as the authors' release).

        The paper gives no T-Flow sizes: width 1024, 16 heads, 24 blocks follow TRELLIS's
        large flow transformer."""
        return cls(**{**PAPER_SIZES, **overrides})


PAPER_SIZES: dict[str, object] = dict(
    bins=1024,
    fourier_width=768,
    width=1024,
    heads=16,
    depth=24,
    latent_dim=16,
    qk_norm=True,
    cg=True,
    cg_res=64,
    cg_channels=128,
    cg_tokens_res=16,
    # the paper's output, stated so that params.yaml's CPU sketch does not leak through the
    # profile's overlay (the sketch needs the T-VAE's offset sketch, off in the paper profile)
    parametrisation="velocity",
    face_weak_prob=None,
)
