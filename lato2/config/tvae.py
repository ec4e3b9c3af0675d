"""T-VAE sizes and knobs (paper §3.1 "Topology VAE"). Defaults are the small CPU model of
params.yaml (tests/test_tvae.py checks they agree);
`TVAEConfig.paper` gives the paper-scale sizes (about 180M trainable parameters)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from lato2.config.base import Section, check_transformer
from lato2.config.train import TrainConfig

_TVAE_TRAIN = TrainConfig(
    lr=2e-3,
    batch_size=2,
    max_steps=2000,
    warmup_steps=20,
    min_lr_ratio=0.05,
    checkpoint_every=300,
    log_every=10,
    procs=0,  # one DDP process per core, as params.yaml
)


class TVAEConfig(Section):
    RETIRED = {"sketch_k": 4, "sketch_ridge": 0.05}  # offset_sketch.SPACING_K, OffsetSketch's ridge
    bins: int = Field(1024, ge=2, le=65536)  # coordinate quantisation per axis (paper 1024)
    fourier_width: int = Field(48, ge=6)  # sinusoid features, multiple of 6 (paper 768)
    width: int = Field(64, ge=8)  # transformer width
    heads: int = Field(4, ge=1)
    # alternating adjacency-masked / full blocks (paper 8); 3 = masked, full, masked
    enc_depth: int = Field(3, ge=1)
    # unmasked decoder blocks; at CPU scale 1 beat 2 (each full block dilutes the latent)
    dec_depth: int = Field(1, ge=1)
    mlp_ratio: float = Field(4.0, gt=0)
    # per-vertex topology latent (paper 16); 48 at CPU scale, where the offset sketch's
    # cross-talk falls as it grows (lato2/tvae/offset_sketch.py; docs/experiments.md)
    latent_dim: int = Field(48, ge=1)
    rope: bool = True  # 3D RoPE on the integer (binned) coordinates
    # RoPE frequencies per axis are base^(-k/F), k < F = head_dim // 6 (in radians per bin)
    rope_base: float = Field(10000.0, gt=1)
    edge_hidden: int = Field(128, ge=1)  # edge MLP hidden width (release: 256)
    edge_depth: int = Field(1, ge=1)  # hidden layers of the edge MLP
    # symmetric bilinear pair term (0 = the paper's head). 16 raised val edge F1, but then
    # one mesh no longer overfits, so it stays off (docs/experiments.md)
    edge_rank: int = Field(0, ge=0)
    # >0: the edge head also sees the binned coordinates times this (0 = the paper's head)
    edge_coord_scale: float = Field(0.0, ge=0)
    # neighbour-offset sketch in the latent mean + its matched-filter pair term
    # (lato2.tvae.offset_sketch; not in the paper). A deterministic T-VAE has no latent,
    # so there it is off whatever this says.
    offset_sketch: bool = True
    sketch_features: int = Field(64, ge=1)  # random Fourier features F of an offset
    sketch_sigma: float = Field(4.0, gt=0)  # their initial frequency scale, per vertex spacing
    sketch_radius: float = Field(3.0, gt=0)  # initial envelope radius of the readout, in spacings
    # least-squares sketch over each vertex's K nearest (0 = the plain sum)
    sketch_solve_k: int = Field(64, ge=0)
    deterministic: bool = False  # paper Table 5 ablation: edges from positions alone
    dense_mask_max_n: int = Field(4096, ge=16)  # above this N, attention goes in query chunks
    # training candidates (lato2.tvae.candidates)
    knn_k: int = Field(16, ge=0)  # hard negatives: nearest non-adjacent vertices per vertex
    num_random_negatives: int = Field(8, ge=0)  # easy negatives: uniform pairs *per vertex*
    kl_weight: float = Field(1e-4, ge=0)
    neg_weight: float = Field(1.0, gt=0)  # scale of the ASL negative term (see losses.py)
    # asymmetric focal loss shape (first LATO: 4, 1, 0.05); 0, 0, 0 is BCE per positive
    focal_gamma_neg: float = Field(4.0, ge=0)
    focal_gamma_pos: float = Field(1.0, ge=0)
    focal_clip: float = Field(0.05, ge=0, lt=1)
    # inference (lato2.tvae.pairs)
    threshold: float = Field(0.5, gt=0, lt=1)  # keep pairs with probability >= threshold
    chunk_size: int = Field(65536, ge=1)  # pairs scored per chunk (bounds memory)
    # kNN candidates (the CPU default: far pairs are barely trained on), or all pairs i<j
    pair_mode: Literal["all", "knn"] = "knn"
    # K of the kNN candidate mode; 64 reaches nearly all true edges of our real meshes
    infer_knn_k: int = Field(64, ge=1)
    calibrate_meshes: int = Field(16, ge=0)  # train meshes that pick `threshold`; 0 = keep it
    # stage (lato2.tvae.stage)
    max_vertices: int = Field(1024, ge=2)  # bigger meshes are skipped in training, not in eval
    recover_max_degree: float = Field(8.0, gt=0)  # denser predicted graphs get no faces
    plot_meshes: int = Field(4, ge=0)  # val meshes drawn in the wireframe PNG
    num_threads: int = Field(1, ge=0)  # torch CPU threads in the stage; 0 = torch default
    train: TrainConfig = _TVAE_TRAIN

    @model_validator(mode="after")
    def _shapes(self) -> TVAEConfig:
        check_transformer(self.fourier_width, self.width, self.heads, self.rope)
        return self

    @classmethod
    def paper(cls, **overrides: object) -> TVAEConfig:
        """Paper scale: 1024 bins, Fourier width 768, d_z = 16, 8 encoder layers.

        Width, heads and decoder depth are not in the paper; these values give ~178.5M
        parameters against the paper's 180M (tests/test_config.py), and
        profiles/paper.yaml carries the same values (tests/test_config.py checks both)."""
        return cls(**{**PAPER_SIZES, **overrides})


PAPER_SIZES: dict[str, object] = dict(
    bins=1024,
    fourier_width=768,
    width=1024,
    heads=16,
    enc_depth=8,
    dec_depth=6,
    latent_dim=16,
    edge_hidden=256,
    edge_coord_scale=0.0,  # the paper's head: decoder states only, MLP only
    edge_rank=0,
    pair_mode="all",  # the paper's decoding (the CPU default scores kNN candidates)
    offset_sketch=False,  # ours, not the paper's: the paper's encoder learns the code
)
