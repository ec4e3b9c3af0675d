"""Classifier-free guidance: ``(1 + w) v_cond - w v_uncond`` (TRELLIS's form; w = 0 is plain
conditional sampling, TRELLIS's V-Flow uses w = 3)."""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

from torch import Tensor

from lato2.flow.sampler import VelocityFn

Cond = TypeVar("Cond")


def cfg_combine(v_cond: Tensor, v_uncond: Tensor, w: float) -> Tensor:
    """The guided velocity; ``v_cond`` itself at w=0 (not a recomputation that an inf or NaN
    in ``v_uncond`` could spoil)."""
    if w == 0:
        return v_cond
    return (1 + w) * v_cond - w * v_uncond


def guided(
    model_fn: Callable[[Tensor, Tensor, Cond], Tensor], cond: Cond, uncond: Cond, w: float
) -> VelocityFn:
    """A ``VelocityFn`` for the sampler from ``model_fn(z_t, t, condition)``.

    ``uncond`` is the dropped condition the model was trained with (zeros, a null token, ...).
    At w=0 the unconditional model is never called: half the cost, and the result is exactly
    the conditional velocity.
    """
    if w == 0:
        return lambda z, t: model_fn(z, t, cond)

    def velocity(z: Tensor, t: Tensor) -> Tensor:
        return cfg_combine(model_fn(z, t, cond), model_fn(z, t, uncond), w)

    return velocity
