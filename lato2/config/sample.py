from __future__ import annotations

from pydantic import Field, field_validator

from lato2.config.base import Section


class SampleConfig(Section):
    """VDF point sampling into Zarr shards."""

    num_points: int = Field(8192, gt=0, description="per mesh; split in four equal parts")
    # raw displacements (first LATO) at the CPU scale: points + vdf are then the vertices
    # themselves, which the small V-VAE learns from far faster than from unit directions.
    # The paper profile uses the release's unit vectors.
    normalize_vdf: bool = False
    meshes_per_shard: int = Field(64, ge=1)
    workers: int = Field(2, ge=1)
    zstd_level: int = Field(3, ge=1, le=22, description="store compression (deterministic)")

    @field_validator("num_points")
    @classmethod
    def _divisible_by_four(cls, v: int) -> int:
        if v % 4:
            raise ValueError("must be a multiple of 4 (four equal sampling modes)")
        return v
