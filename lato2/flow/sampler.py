"""Euler sampling of a rectified flow, from noise at t=1 to data at t=0.

The velocity model predicts ``eps - z`` (``objective.velocity_target``), so a step
``z <- z + (t_next - t) v`` with t decreasing moves toward the data. Deterministic given the
noise: no draw happens here (use ``noise.noise_like`` with a seeded generator). No
``torch.no_grad`` either: callers pick inference mode, or keep gradients (e.g. guidance by
differentiation).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import torch
from torch import Tensor

from lato2.flow.objective import interpolate
from lato2.flow.timesteps import rescale as rescale_time

VelocityFn = Callable[[Tensor, Tensor], Tensor]
"""``velocity_fn(z_t, t) -> v``: ``t`` is a 0-d tensor, the same time for every sample (a
model that embeds a per-sample time expands it, e.g. ``t.expand(batch_size)``)."""


@dataclass(frozen=True)
class Inpaint:
    """Hold the entries ``mask`` of the latent at ``known`` (editing: a kept part of a mesh).

    Before every velocity evaluation the known entries are replaced by ``known`` re-noised to
    the current t with a fixed ``noise`` (default: the sampler's own initial noise, which makes
    the replacement the identity at t=1), so the model always sees a consistent point of the
    known entries' straight path; at t=0 they equal ``known`` exactly. ``mask`` is bool,
    aligned with the latent's leading axes: ``[N]`` (or ``[B, L]``) holds whole tokens,
    ``[N, C]`` single channels.
    """

    known: Tensor
    mask: Tensor
    noise: Tensor | None = None

    def apply(self, z: Tensor, t: Tensor, noise: Tensor) -> Tensor:
        """``z`` with its known entries set to ``(1 - t) known + t noise``."""
        held = interpolate(self.known, self.noise if self.noise is not None else noise, t)
        mask = self.mask.reshape(*self.mask.shape, *([1] * (z.ndim - self.mask.ndim)))
        return torch.where(mask, held, z)


def time_grid(steps: int, rescale: float = 1.0) -> Tensor:
    """``steps + 1`` times from 1 down to 0 (uniform, then ``timesteps.rescale``), as a CPU
    float64 tensor: the step sizes then do not depend on the latent's dtype or device (some
    accelerators have no float64)."""
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    return rescale_time(torch.linspace(1.0, 0.0, steps + 1, dtype=torch.float64), rescale)


def euler_steps(
    velocity_fn: VelocityFn,
    noise: Tensor,
    steps: int,
    rescale: float = 1.0,
    inpaint: Inpaint | None = None,
) -> Iterator[Tensor]:
    """Yield the latent at every time of ``time_grid``: first the noise (held entries set), then
    the state after each Euler step; the last one is the sample at t=0."""
    if inpaint is not None and inpaint.known.shape != noise.shape:
        raise ValueError(f"inpaint known {tuple(inpaint.known.shape)}, noise {tuple(noise.shape)}")
    grid = time_grid(steps, rescale).tolist()

    def at(k: int) -> Tensor:
        return torch.tensor(grid[k], dtype=noise.dtype, device=noise.device)

    z = noise if inpaint is None else inpaint.apply(noise, at(0), noise)
    yield z
    for k in range(steps):
        v = velocity_fn(z, at(k))
        if v.shape != z.shape:
            raise ValueError(f"velocity_fn returned {tuple(v.shape)} for z {tuple(z.shape)}")
        z = z + (grid[k + 1] - grid[k]) * v
        if inpaint is not None:  # every yielded state is on the known entries' path
            z = inpaint.apply(z, at(k + 1), noise)
        yield z


def sample(
    velocity_fn: VelocityFn,
    noise: Tensor,
    steps: int,
    rescale: float = 1.0,
    inpaint: Inpaint | None = None,
) -> Tensor:
    """The Euler sample at t=0 started from ``noise`` (at t=1)."""
    z = noise
    for z in euler_steps(velocity_fn, noise, steps, rescale, inpaint):  # noqa: B007
        pass  # keep only the current state: the trajectory of a large latent is large
    return z


def trajectory(
    velocity_fn: VelocityFn,
    noise: Tensor,
    steps: int,
    rescale: float = 1.0,
    inpaint: Inpaint | None = None,
) -> list[Tensor]:
    """All ``steps + 1`` states of ``euler_steps`` (for figures and debugging)."""
    return list(euler_steps(velocity_fn, noise, steps, rescale, inpaint))
