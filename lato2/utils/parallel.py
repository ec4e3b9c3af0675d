"""Order-preserving process-pool map with a progress bar; workers=1 runs inline (debuggable)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import TypeVar

from lato2.utils.progress import progress

T = TypeVar("T")
R = TypeVar("R")


def pmap(fn: Callable[[T], R], items: Sequence[T], workers: int, desc: str) -> list[R]:
    """Results come back in input order, so outputs never depend on ``workers``.

    For calls that may crash or hang the interpreter, use ``lato2.utils.isolated.isolated_map``.
    """
    out: list[R] = []
    with progress(len(items), desc) as bar:
        if workers <= 1 or len(items) <= 1:
            for x in items:
                out.append(fn(x))
                bar.update(1)
            return out
        with ProcessPoolExecutor(max_workers=workers) as ex:
            for r in ex.map(fn, items, chunksize=max(1, len(items) // (workers * 8))):
                out.append(r)
                bar.update(1)
    return out
