"""Base class for every params.yaml section: unknown keys are errors, not silently ignored."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


def check_transformer(fourier_width: int, width: int, heads: int, rope: bool) -> None:
    """The shape rules every vertex-token transformer config shares (T-VAE, T-Flow)."""
    if fourier_width % 6:
        raise ValueError("fourier_width must be a multiple of 6 (3 axes x sin/cos)")
    if width % heads:
        raise ValueError("width must be divisible by heads")
    if rope and width // heads < 6:
        raise ValueError("rope needs width/heads >= 6")
