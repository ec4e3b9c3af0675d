"""Torch CPU thread count for one block of work."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run with ``n`` torch CPU threads (0: leave as is), then restore the old count.

    On a small shared CPU two threads per process oversubscribe the cores; a T-VAE step
    measured 10x slower with 2 threads than with 1 while other jobs ran."""
    old = torch.get_num_threads()
    if n:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)
