from __future__ import annotations

from pydantic import Field

from lato2.config.base import Section


class SynthConfig(Section):
    """Procedural meshes (the paper uses 100K); the default is small enough for CPU CI."""

    count: int = Field(200, ge=0)
    max_vertices: int = Field(4000, ge=8)
    workers: int = Field(2, ge=1)
    compose_fraction: float = Field(0.3, ge=0, le=1, description="meshes made of several parts")
    max_parts: int = Field(4, ge=2, le=16, description="parts in a composed mesh")
    subdivide_fraction: float = Field(0.4, ge=0, le=1, description="parts quad-subdivided")
    deform_fraction: float = Field(0.5, ge=0, le=1, description="chance of each warp per part")
    triangulate_fraction: float = Field(0.25, ge=0, le=1, description="meshes made all-triangle")
    preview_count: int = Field(12, ge=0, le=64, description="meshes drawn into preview.png")
