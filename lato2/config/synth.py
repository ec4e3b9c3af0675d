from __future__ import annotations

from pydantic import Field

from lato2.config.base import Section


class SynthConfig(Section):
    """Procedural meshes (the paper uses 100K); the default is small enough for CPU CI."""

    count: int = Field(200, ge=0)
    max_vertices: int = Field(4000, ge=8)
    workers: int = Field(2, ge=1)
