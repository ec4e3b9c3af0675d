"""Generation and the paper's evaluation tables (`generate`, `eval-generate`, `evaluate`)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from lato2.config.base import Section
from lato2.config.close import CloseConfig


class GenerateConfig(Section):
    RETIRED = {"spread_step": 0.5, "spread_neighbours": 6}  # refine.spread's defaults
    split: Literal["train", "val", "test"] = "test"  # meshes the generate/evaluate stages use
    # meshes of the split the generate/evaluate stages use: real (non-synthetic) first, then
    # in store order; 0 = all. The CPU budget of the default DAG sets it (docs/experiments.md)
    max_meshes: int = Field(6, ge=0)
    gallery_meshes: int = Field(8, ge=0)  # rows of gallery.png (all meshes' OBJs are written)
    # vertex-count control: N = s x the true count for each s (1 is the generate stage's run)
    count_scales: tuple[float, ...] = (0.5, 1.0, 2.0)
    poisson_depth: int = Field(8, ge=4, le=12)  # Screened Poisson octree depth (the anchor)
    # vertex-count control: "decode", the V-VAE keeps the N most probable fine voxels of the
    # V-Flow's latent (VVAE.decode); "flow", only the V-Flow's count embedding c_vn (the
    # paper), which at CPU scale does not set the count (docs/experiments.md, "Vertex-count
    # control at decoding")
    count_control: Literal["decode", "flow"] = "decode"
    num_threads: int = Field(0, ge=0)  # torch CPU threads; 0 = torch default (every core)
    # geometric refinement (lato2/generate/refine.py): with count control at decoding the
    # V-VAE keeps vertex_oversample x N voxels and farthest-point sampling keeps N (1 = the
    # paper: the N most probable); snap moves each vertex onto the plane of its
    # snap_neighbours nearest condition points
    vertex_oversample: int = Field(4, ge=1, le=64)
    snap: bool = True
    snap_neighbours: int = Field(8, ge=3, le=64)
    # after snapping, rounds in which crowded vertices push apart along the condition's
    # surface (refine.spread; 0 = off), needs snap
    spread_iterations: int = Field(3, ge=0, le=32)
    # after the T-Flow's faces, the hole closing (lato2.config.close, the rules editing
    # shares: close.close_holes off skips the three steps below as well); generation has no
    # parts, so its refill_plain stays false, as it always was
    close: CloseConfig = CloseConfig(refill_plain=False)
    # before the closing, drop the faces whose normal agrees with those of their
    # snap_neighbours nearest condition points by less than this mean |cos| (0 = off). The
    # higher, the more vertices lose every face, which the count error pays for (what each
    # value costs: docs/experiments.md, "The dev set, all 37")
    min_normal_agreement: float = Field(0.4, ge=0.0, le=1.0)
    # leave out the faces (the T-Flow's, fills, fans) with a point farther from the
    # condition than this x the local point spacing (its snap_neighbours-th neighbour
    # distance; lato2.topology.off_surface): a gap of the cloud stays open (0 = off; what
    # each value costs: docs/experiments.md, "Faces that leave the condition")
    off_surface: float = Field(1.5, ge=0.0)
    # after the closing, passes of edge flips that turn triangle pairs toward the
    # condition's normals (lato2.topology.flips; 0 = off)
    normal_flip_passes: int = Field(4, ge=0, le=32)

    @model_validator(mode="after")
    def _scales(self) -> GenerateConfig:
        if 1.0 not in self.count_scales or any(s <= 0 for s in self.count_scales):
            raise ValueError("count_scales must be positive and include 1.0")
        if list(self.count_scales) != sorted(self.count_scales):
            raise ValueError("count_scales must be increasing")
        return self
