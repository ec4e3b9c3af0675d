"""Training times t in (0, 1) and the sampler's time rescale.

A logit-normal puts most training times mid-path, where the velocity is hardest to predict
(SD3's argument); TRELLIS's mean 1, std 1 shifts the median to sigmoid(1) = 0.73, toward noise. Draws come from an explicit
``torch.Generator`` when given (reproducible per stream), else from torch's global RNG; either
way they are device-independent (``lato2.flow.noise.draw``).
"""

from __future__ import annotations

from typing import Literal

import torch
from torch import Tensor

from lato2.flow.noise import draw

TimeDistribution = Literal["logit_normal", "uniform"]


def logit_normal(
    n: int,
    mean: float = 1.0,
    std: float = 1.0,
    generator: torch.Generator | None = None,
    device: torch.device | str | None = None,
    dtype: torch.dtype = torch.float32,
) -> Tensor:
    """``n`` draws of sigmoid(mean + std * N(0, 1)), in (0, 1)."""
    if std <= 0:
        raise ValueError(f"logit-normal std must be > 0, got {std}")
    return torch.sigmoid(mean + std * draw("normal", (n,), generator, device, dtype))


def uniform(
    n: int,
    generator: torch.Generator | None = None,
    device: torch.device | str | None = None,
    dtype: torch.dtype = torch.float32,
) -> Tensor:
    """``n`` draws of U[0, 1)."""
    return draw("uniform", (n,), generator, device, dtype)


def sample_times(
    n: int,
    distribution: TimeDistribution = "logit_normal",
    mean: float = 1.0,
    std: float = 1.0,
    generator: torch.Generator | None = None,
    device: torch.device | str | None = None,
) -> Tensor:
    """One t per sample, by name, so a config field can pick the distribution."""
    if distribution == "logit_normal":
        return logit_normal(n, mean, std, generator, device)
    if distribution == "uniform":
        return uniform(n, generator, device)
    raise ValueError(f"unknown time distribution {distribution!r}")


def rescale(t: Tensor | float, s: float) -> Tensor | float:
    """TRELLIS's time rescale ``s t / (1 + (s - 1) t)``: monotone on [0, 1], fixes 0 and 1,
    identity at s=1; s > 1 spends more of a uniform step grid at high noise."""
    if s <= 0:
        raise ValueError(f"rescale s must be > 0, got {s}")
    if s == 1:
        return t
    return s * t / (1 + (s - 1) * t)
