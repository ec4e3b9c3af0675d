"""V-Flow sizes and knobs (paper §3.1 "Vertex Flow"): a sparse flow transformer over the
active cells of the structure S, on normalised V-VAE latents, with adaLN-Zero on the timestep
plus the vertex-count factor c_vn = log2 N and cross-attention to point-cloud condition
tokens. Defaults are a small CPU model; `VFlowConfig.paper` gives 12 blocks at TRELLIS's
widths (the paper's V-Flow follows TRELLIS's sparse DiT)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from lato2.config.base import Section
from lato2.config.train import TrainConfig

_VFLOW_TRAIN = TrainConfig(
    lr=2e-3,
    batch_size=2,
    max_steps=300,
    warmup_steps=20,
    min_lr_ratio=0.05,
    checkpoint_every=100,
    log_every=10,
    procs=0,
    ddp_find_unused=True,
)


class VFlowConfig(Section):
    # transformer width (full attention is most of a step); >= latent_channels (validated)
    width: int = Field(128, ge=8)
    heads: int = Field(4, ge=1)
    depth: int = Field(4, ge=1)  # blocks: adaLN-Zero, self-attention, cross-attention, MLP
    mlp_ratio: float = Field(4.0, gt=0)
    qk_norm: bool = True  # RMSNorm on queries and keys (bounded logits at any latent scale)
    # QK-norm's learned logit temperature, starting at this logit for an aligned query and
    # key (None: plain QK-norm, logits below sqrt(head_dim); docs/experiments.md ablates 10)
    qk_logit_scale: float | None = Field(None, gt=0)
    rope: bool = True  # 3D RoPE on the integer cell coordinates in self-attention
    rope_base: float = Field(10000.0, gt=1)
    # self-attention over all cells of S (the paper's), or over each cell's attn_k nearest
    # cells (O(N k) instead of O(N^2): at CPU scale full attention is most of a step)
    attention: Literal["full", "knn"] = "full"
    attn_k: int = Field(32, ge=1)
    pos_width: int = Field(48, ge=6)  # fixed sin-cos code of the cell (absolute position)
    latent_channels: int = Field(128, ge=1)  # = vvae.latent_channels (the stage checks)
    latent_res: int = Field(16, ge=1)  # = grid.latent_res (the stage checks)
    time_freq_dim: int = Field(256, ge=2)  # sinusoids of t*1000 before the timestep MLP
    # condition encoder: cond_points noisy points (+ normals) -> cond_tokens farthest-point
    # centres, each a PointNet over its cond_group nearest points
    cond_points: int = Field(2048, ge=1)
    cond_tokens: int = Field(64, ge=1)
    cond_group: int = Field(32, ge=1)
    cond_width: int = Field(64, ge=4)  # PointNet hidden width
    cond_normals: bool = True  # read the points' normals too (the store has them)
    # add to each cell's token a PointNet mean of the condition points inside it (ours: the
    # global tokens alone carried no usable signal, docs/experiments.md)
    cond_local: bool = True
    cond_noise: float = Field(0.005, ge=0)  # std of the training-time position noise
    cond_dropout: float = Field(0.1, ge=0, le=1)  # P(condition dropped) for CFG
    fourier_width: int = Field(48, ge=6)  # sinusoids of a token centre, multiple of 6
    # training times: logit-normal(t_mean, t_std) (TRELLIS: 1, 1), or uniform
    t_distribution: Literal["logit_normal", "uniform"] = "logit_normal"
    t_mean: float = 0.0
    t_std: float = Field(1.0, gt=0)
    # sampler: Euler t=1 -> 0 in `steps` steps, TRELLIS's rescale, CFG weight
    # (1 + w) v_cond - w v_uncond (w = 0: conditional only)
    steps: int = Field(24, ge=1)
    rescale: float = Field(1.0, gt=0)
    cfg: float = Field(0.0, ge=0)
    num_threads: int = Field(1, ge=0)  # torch CPU threads in the stage; 0 = torch default
    dense_mask_max_n: int = Field(4096, ge=16)  # above this N, attention goes in query chunks
    max_cells: int = Field(4096, ge=1)  # train meshes with more cells in S are left out
    train: TrainConfig = _VFLOW_TRAIN

    @model_validator(mode="after")
    def _shapes(self) -> VFlowConfig:
        if self.width % self.heads:
            raise ValueError("width must be divisible by heads")
        if self.qk_logit_scale is not None and not self.qk_norm:
            raise ValueError("qk_logit_scale is QK-norm's temperature: it needs qk_norm true")
        if self.width < self.latent_channels:
            raise ValueError(
                f"width ({self.width}) must be >= latent_channels ({self.latent_channels}): the "
                "velocity head Linear(width -> latent_channels) has rank width, so in the other "
                "latent directions every sample would stay its starting noise"
            )
        if self.rope and self.width // self.heads < 6:
            raise ValueError("rope needs width/heads >= 6")
        if self.fourier_width % 6 or self.pos_width % 6:
            raise ValueError("fourier_width and pos_width must be multiples of 6 (3 axes x 2)")
        if self.time_freq_dim % 2:
            raise ValueError("time_freq_dim must be even (sin/cos pairs)")
        if self.cond_tokens > self.cond_points or self.cond_group > self.cond_points:
            raise ValueError("cond_tokens and cond_group must be <= cond_points")
        return self

    @classmethod
    def paper(cls, **overrides: object) -> VFlowConfig:
        """12 blocks (the paper) at TRELLIS's sparse-flow width 1024 / 16 heads, on the
        paper's 32-channel latent at 64^3, with 8,192 condition points in 512 tokens."""
        return cls(**{**PAPER_SIZES, **overrides})


PAPER_SIZES: dict[str, object] = dict(
    width=1024,
    heads=16,
    depth=12,
    latent_channels=32,
    latent_res=64,
    pos_width=192,
    fourier_width=192,
    cond_points=8192,
    cond_tokens=512,
    cond_group=32,
    cond_width=256,
)
