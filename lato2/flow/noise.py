"""Seeded draws that do not depend on the device a flow runs on.

A CPU and a CUDA generator given the same seed produce different streams. Drawing on the
generator's own device and then moving the result makes the noise of a sample depend on
(seed, keys) only, so a sample generated on a GPU can be reproduced on a CPU and vice versa.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from lato2.utils.seeding import stable_hash


def generator_for(seed: int, *keys: object) -> torch.Generator:
    """A CPU generator seeded from (seed, keys), like ``lato2.utils.seeding.rng_for``."""
    return torch.Generator(device="cpu").manual_seed(stable_hash(seed, *keys))


def draw(
    kind: str,
    shape: Sequence[int],
    generator: torch.Generator | None = None,
    device: torch.device | str | None = None,
    dtype: torch.dtype = torch.float32,
) -> Tensor:
    """``torch.randn`` (kind 'normal') or ``torch.rand`` ('uniform') of ``shape``, drawn on the
    generator's device (the global RNG's CPU stream without one) and moved to ``device``."""
    fn = {"normal": torch.randn, "uniform": torch.rand}[kind]
    src = generator.device if generator is not None else torch.device("cpu")
    x = fn(tuple(shape), generator=generator, device=src, dtype=dtype)
    return x if device is None else x.to(device)


def noise_like(
    shape_or_tensor: Sequence[int] | Tensor,
    generator: torch.Generator | None = None,
    device: torch.device | str | None = None,
    dtype: torch.dtype | None = None,
) -> Tensor:
    """Standard normal noise of a shape (or of a tensor's shape, device and dtype)."""
    if isinstance(shape_or_tensor, Tensor):
        shape = shape_or_tensor.shape
        device = shape_or_tensor.device if device is None else device
        dtype = shape_or_tensor.dtype if dtype is None else dtype
    else:
        shape = shape_or_tensor
    return draw("normal", shape, generator, device, dtype or torch.float32)
