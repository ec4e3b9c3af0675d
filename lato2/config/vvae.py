"""V-VAE sizes, loss weights, ablation switches and its training knobs (paper §3.1).

Defaults are a small CPU model that trains in minutes at the default 128^3 / 16^3 grids;
`VVAEConfig.paper` gives the paper-scale sizes (about 320M trainable parameters).
Per-level channel widths double per ×2 step: ``min(base * 2**k, max)`` at ``k`` steps below
the fine grid, so one config fits any (fine_res, latent_res) pair.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from lato2.config.base import Section
from lato2.config.train import TrainConfig

_VVAE_TRAIN = TrainConfig(
    lr=3e-3,
    batch_size=2,
    max_steps=1000,  # the DAG budget (docs/experiments.md)
    warmup_steps=20,
    min_lr_ratio=0.05,
    checkpoint_every=300,
    log_every=10,
)


class VVAEConfig(Section):
    # the skip reads the latent token before the decoder's transformer (VVAE.skip_norm)
    RETIRED = {"skip_source": "latent"}
    # encoder: PointNet -> scatter-mean into the fine grid -> strided residual blocks
    point_width: int = Field(32, ge=4)  # PointNet hidden width
    enc_base_channels: int = Field(8, ge=4)  # channels at the fine grid
    enc_max_channels: int = Field(64, ge=4)
    enc_blocks: int = Field(1, ge=0)  # residual blocks per level, after each downsample
    # transformers at the latent grid (paper: width 512, 8 heads)
    width: int = Field(64, ge=8)
    heads: int = Field(4, ge=1)
    enc_depth: int = Field(2, ge=0)  # encoder sparse-transformer blocks
    dec_depth: int = Field(2, ge=0)  # decoder latent-transformer blocks
    mlp_ratio: float = Field(4.0, gt=0)
    attention: Literal["full", "window"] = "full"
    window: int = Field(8, ge=1)  # window edge in latent voxels (attention="window")
    latent_channels: int = Field(128, ge=1)  # paper: 32 (why 128 at CPU scale: docs/params.md)
    # latent voxels: "store" = the store's coarse_coords (cells holding a point or a vertex;
    # a vertex exactly on a cell face can sit in a cell no point reaches), "points" = only
    # the cells the sampled points reach
    latent_support: Literal["store", "points"] = "store"
    # decoder: per level subdivide -> conv -> prune head -> cross-attention to the latent
    dec_base_channels: int = Field(8, ge=4)  # channels at the fine grid
    dec_max_channels: int = Field(64, ge=4)
    dec_blocks: int = Field(1, ge=0)  # residual conv blocks per level
    cross_heads: int = Field(4, ge=1)
    # every decoder voxel also reads its ancestor latent token + its position in that cell
    latent_skip: bool = True
    prune_threshold: float = Field(0.5, gt=0, lt=1)
    # per-level thresholds, latent level first; () = prune_threshold everywhere. The stage
    # fills them by F1 on `calibrate_meshes` train meshes (lato2/vvae/calibrate.py)
    prune_thresholds: tuple[float, ...] = ()
    calibrate_meshes: int = Field(16, ge=0)  # 0 = keep the thresholds as configured
    # initial keep probability of every prune head (focal-loss prior): a fresh decoder then
    # prunes almost everything instead of keeping every child
    prune_prior: float = Field(0.01, gt=0, lt=1)
    # ablations (paper Table 4)
    offset_head: bool = True  # False: vertices at fine voxel centres
    # False: pool points straight into the latent grid. Off at the CPU scale: in a 250-step
    # budget the strided path never learned which latent cells hold vertices
    # (docs/experiments.md); the paper profile turns it on.
    vdf_downsample: bool = False
    # add to the latent mean a sketch of the VDF's own vertices (p + d, raw VDF only): per
    # latent cell the sum of a learned code per fine sub-cell holding one
    # (lato2.vvae.blocks.VertexPool). Ours, not the paper's; the paper profile is off
    vertex_pool: bool = True
    # read those codes back in the decoder as a matched filter added to each level's prune
    # logits (needs vertex_pool; lato2.vvae.model.VVAE._sketch_logits)
    sketch_readout: bool = True
    # the pool's code of a fine cell: one code per fine sub-cell (false), or the sum of one
    # code per decoder level of the sub-cell holding it there (true; VertexPool docstring)
    sketch_tree: bool = True
    # the codes themselves: learned (random at init), or fixed low-frequency Fourier codes of
    # the sub-cell's position (needs sketch_tree off), whose average over likely sub-cells
    # still decodes near them (lato2.vvae.blocks.fourier_codes)
    sketch_codes: Literal["learned", "fourier"] = "learned"
    # the decoder also reads, at every level, the surface points inside each voxel (the
    # condition cloud at generation; lato2.nn.cell_points). Ours, not the paper's: a latent
    # then has to carry only what the surface does not show of the vertices
    decoder_points: bool = False
    # loss weights
    focal_weight: float = Field(1.0, ge=0)  # every level's asymmetric focal loss
    focal_level_weights: tuple[float, ...] = ()  # coarse->fine multipliers; () = all 1
    # asymmetric focal loss shape (first LATO: 4, 1, 0.05); 0, 0, 0 is BCE per positive
    focal_gamma_neg: float = Field(4.0, ge=0)
    focal_gamma_pos: float = Field(1.0, ge=0)
    focal_clip: float = Field(0.05, ge=0, lt=1)
    offset_weight: float = Field(1.0, ge=0)
    kl_weight: float = Field(1e-6, ge=0)
    # sparse backend (lato2.sparse): the pure-torch one runs everywhere
    backend: Literal["torch", "spconv"] = "torch"
    # points per mesh fed to the encoder at each training step (a fresh random subset every
    # step; 0 = all stored points); evaluation always uses all of them
    train_points: int = Field(8192, ge=0)
    # torch intra-op threads for train-vvae / eval-vvae; 0 = torch's default. On a small
    # shared CPU one thread is faster: sparse ops are gather/scatter bound and oversubscribed
    # threads stall each other
    num_threads: int = Field(1, ge=0)
    # stage
    plot_meshes: int = Field(4, ge=0)  # val meshes drawn in the Figure 6a style PNG
    train: TrainConfig = _VVAE_TRAIN

    @model_validator(mode="after")
    def _shapes(self) -> VVAEConfig:
        if self.width % self.heads:
            raise ValueError("width must be divisible by heads")
        if self.enc_base_channels > self.enc_max_channels:
            raise ValueError("enc_base_channels must be <= enc_max_channels")
        if self.dec_base_channels > self.dec_max_channels:
            raise ValueError("dec_base_channels must be <= dec_max_channels")
        if self.sketch_codes == "fourier" and self.sketch_tree:
            raise ValueError(
                "sketch_codes 'fourier' is one code per fine sub-cell: set sketch_tree false"
            )
        if self.sketch_readout and not self.vertex_pool:
            raise ValueError("sketch_readout reads the vertex_pool codes: turn vertex_pool on")
        if any(not 0 < t < 1 for t in self.prune_thresholds):
            raise ValueError("prune_thresholds must lie in (0, 1)")
        if any(w < 0 for w in self.focal_level_weights):
            raise ValueError("focal_level_weights must be >= 0")
        return self

    def threshold(self, level: int) -> float:
        """Prune threshold of decoder level ``level`` (0 = the latent grid)."""
        return self.prune_thresholds[level] if self.prune_thresholds else self.prune_threshold

    def enc_channels(self, steps_below_fine: int) -> int:
        return min(self.enc_base_channels * 2**steps_below_fine, self.enc_max_channels)

    def dec_channels(self, steps_below_fine: int) -> int:
        return min(self.dec_base_channels * 2**steps_below_fine, self.dec_max_channels)

    @classmethod
    def paper(cls, **overrides: object) -> VVAEConfig:
        """Paper scale (1024^3 -> 64^3, width 512, 8 heads, 32 latent channels).

        Depths and per-level channels are not in the paper; these values give about the
        paper's 320M trainable parameters (tests/test_config.py), and profiles/paper.yaml
        carries the same values (tests/test_config.py checks both)."""
        sizes: dict[str, object] = dict(PAPER_SIZES)
        sizes.update(overrides)
        return cls(**sizes)


PAPER_SIZES: dict[str, object] = dict(
    vdf_downsample=True,
    vertex_pool=False,  # the paper profile keeps the release's unit VDF
    sketch_readout=False,
    sketch_tree=False,
    decoder_points=False,  # ours: the paper's decoder reads only the latent
    kl_weight=1e-6,
    point_width=128,
    enc_base_channels=64,
    enc_max_channels=512,
    enc_blocks=3,
    width=512,
    heads=8,
    enc_depth=24,
    dec_depth=24,
    attention="window",
    window=8,
    latent_channels=32,
    dec_base_channels=64,
    dec_max_channels=512,
    dec_blocks=3,
    cross_heads=8,
)
