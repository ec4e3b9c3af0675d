"""Exponential moving average of the parameters (buffers are taken live from the model)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch
from torch import nn


class EMA:
    """Shadow fp32 copies of ``model``'s parameters, updated after every optimizer step.

    The effective decay is ``min(decay, (1 + n) / (10 + n))`` after ``n`` updates, so a short
    run's average is not dominated by the random initialisation (0.9 at n=80, 0.999 at n~9000).
    """

    def __init__(self, model: nn.Module, decay: float) -> None:
        if not 0.0 < decay < 1.0:
            raise ValueError(f"EMA decay must be in (0, 1), got {decay}")
        self.decay = decay
        self.names = [n for n, _ in model.named_parameters()]
        self.shadow = [p.detach().clone().float() for _, p in model.named_parameters()]

    def _params(self, model: nn.Module) -> list[torch.Tensor]:
        params = dict(model.named_parameters())
        if list(params) != self.names:
            raise ValueError("model parameters differ from the ones the EMA was built for")
        return [params[n] for n in self.names]

    @torch.no_grad()
    def update(self, model: nn.Module, num_updates: int) -> None:
        """Blend in the current weights; ``num_updates`` counts optimizer steps done so far."""
        d = min(self.decay, (1.0 + num_updates) / (10.0 + num_updates))
        current = [p.detach().float() for p in self._params(model)]
        torch._foreach_lerp_(self.shadow, current, 1.0 - d)

    def state_dict(self) -> dict[str, torch.Tensor]:
        return dict(zip(self.names, self.shadow, strict=True))

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        if sorted(state) != sorted(self.names):
            raise ValueError("EMA checkpoint names do not match the model's parameters")
        for i, n in enumerate(self.names):
            self.shadow[i].copy_(state[n])

    @torch.no_grad()
    def copy_to(self, model: nn.Module) -> None:
        for p, s in zip(self._params(model), self.shadow, strict=True):
            p.copy_(s)

    @contextmanager
    def applied(self, model: nn.Module) -> Iterator[nn.Module]:
        """Temporarily swap the EMA weights into ``model`` (for validation)."""
        backup = [p.detach().clone() for p in self._params(model)]
        self.copy_to(model)
        try:
            yield model
        finally:
            with torch.no_grad():
                for p, b in zip(self._params(model), backup, strict=True):
                    p.copy_(b)
