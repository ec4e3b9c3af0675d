"""Base class for every params.yaml section: unknown keys are errors, not silently ignored."""

from __future__ import annotations

from typing import Any, ClassVar

from pydantic import BaseModel, ConfigDict, model_validator


class Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)

    # Settings a section no longer has, each with the value the code now fixes. A params file
    # or a checkpoint's model.json written before the removal still loads when it holds that
    # value; any other value is an error, since the code can no longer honour it.
    RETIRED: ClassVar[dict[str, object]] = {}

    @model_validator(mode="before")
    @classmethod
    def _drop_retired(cls, data: Any) -> Any:
        if not isinstance(data, dict) or not cls.RETIRED:
            return data
        for key, fixed in cls.RETIRED.items():
            if key in data and data[key] != fixed:
                raise ValueError(
                    f"{key} is no longer a setting: lato2 fixes it at {fixed!r}, got {data[key]!r}"
                )
        return {k: v for k, v in data.items() if k not in cls.RETIRED}


def check_transformer(fourier_width: int, width: int, heads: int, rope: bool) -> None:
    """The shape rules every vertex-token transformer config shares (T-VAE, T-Flow)."""
    if fourier_width % 6:
        raise ValueError("fourier_width must be a multiple of 6 (3 axes x sin/cos)")
    if width % heads:
        raise ValueError("width must be divisible by heads")
    if rope and width // heads < 6:
        raise ValueError("rope needs width/heads >= 6")
