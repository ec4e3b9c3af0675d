"""Order-preserving process-pool map with a progress bar; workers=1 runs inline (debuggable)."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import TypeVar

from tqdm import tqdm

T = TypeVar("T")
R = TypeVar("R")


def pmap(fn: Callable[[T], R], items: Sequence[T], workers: int, desc: str) -> list[R]:
    """Results come back in input order, so outputs never depend on ``workers``."""
    bar = dict(total=len(items), desc=desc, unit="item", dynamic_ncols=True, mininterval=1.0)
    if workers <= 1 or len(items) <= 1:
        return [fn(x) for x in tqdm(items, **bar)]
    with ProcessPoolExecutor(max_workers=workers) as ex:
        it: Iterable[R] = ex.map(fn, items, chunksize=max(1, len(items) // (workers * 8)))
        return list(tqdm(it, **bar))
