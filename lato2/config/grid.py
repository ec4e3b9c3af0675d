from __future__ import annotations

from pydantic import Field, field_validator

from lato2.config.base import Section


def _power_of_two(v: int) -> int:
    if v & (v - 1):
        raise ValueError("must be a power of two")
    return v


class GridConfig(Section):
    """Voxel grids. Cell centres are (i + 0.5)/res - 0.5 in [-0.5, 0.5]^3."""

    fine_res: int = Field(128, ge=2, le=4096)
    latent_res: int = Field(16, ge=1, le=4096)

    _p2 = field_validator("fine_res", "latent_res")(classmethod(lambda cls, v: _power_of_two(v)))
