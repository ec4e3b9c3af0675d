from __future__ import annotations

from pydantic import Field, model_validator

from lato2.config.base import Section


class SplitConfig(Section):
    """Deterministic train/val/test split by a hash of the mesh id."""

    val_fraction: float = Field(0.1, ge=0, lt=1)
    test_fraction: float = Field(0.1, ge=0, lt=1)
    salt: str = Field("", description="hashed with each id; change it to draw another split")

    @model_validator(mode="after")
    def _sum(self) -> SplitConfig:
        if self.val_fraction + self.test_fraction >= 1:
            raise ValueError("val_fraction + test_fraction must be < 1")
        return self
