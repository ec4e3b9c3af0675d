"""Order-preserving map with one forked process per item, for calls that may crash or hang.

Native libraries (pymeshlab, trimesh) can segfault or loop on hostile input. A process per item
turns that into a value the caller chooses (``on_failure``) instead of a dead stage; a process
pool would lose every item queued on a worker that dies.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import time
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection, wait
from typing import TypeVar

from lato2.utils.progress import progress

T = TypeVar("T")
R = TypeVar("R")
_PENDING = object()  # a slot not answered yet (``None`` may be a real result)


def _child(fn: Callable[[T], R], item: T, conn: Connection) -> None:
    conn.send(fn(item))
    conn.close()


def exit_reason(code: int | None) -> str:
    """``worker_crash: SIGSEGV`` (or the exit code) for a child that died without answering."""
    if code is not None and code < 0:
        try:
            return f"worker_crash: {signal.Signals(-code).name}"
        except ValueError:
            return f"worker_crash: signal {-code}"
    return f"worker_crash: exit code {code}"


def isolated_map(
    fn: Callable[[T], R],
    items: Sequence[T],
    workers: int,
    timeout_s: float,
    on_failure: Callable[[T, str], R],
    desc: str,
    unit: str = "item",
) -> list[R]:
    """``[fn(x) for x in items]``, each call in its own process, ``workers`` at a time.

    A child that dies without answering yields ``on_failure(x, "worker_crash: ...")``; one
    that runs past ``timeout_s`` is killed and yields ``on_failure(x, "timeout: over N s")``.
    Results are in the order of ``items``, so the output never depends on ``workers``.
    ``fn`` must return a picklable value; fork is used where available, so it needs no pickling.
    """
    methods = mp.get_all_start_methods()
    ctx = mp.get_context("fork" if "fork" in methods else "spawn")
    out: list = [_PENDING] * len(items)
    active: dict[int, tuple] = {}  # item index -> (process, connection, deadline)
    todo = iter(range(len(items)))
    with progress(len(items), desc, unit) as bar:
        while True:
            while len(active) < max(1, workers):
                i = next(todo, None)
                if i is None:
                    break
                recv, send = ctx.Pipe(duplex=False)
                proc = ctx.Process(target=_child, args=(fn, items[i], send), daemon=True)
                proc.start()
                send.close()
                active[i] = (proc, recv, time.monotonic() + timeout_s)
            if not active:
                break
            soonest = min(d for _, _, d in active.values())
            ready = wait(
                [c for _, c, _ in active.values()], timeout=max(0.0, soonest - time.monotonic())
            )
            for i, (proc, conn, deadline) in list(active.items()):
                if conn in ready:
                    try:
                        out[i] = conn.recv()
                    except (EOFError, OSError):
                        proc.join()
                        out[i] = on_failure(items[i], exit_reason(proc.exitcode))
                elif time.monotonic() >= deadline:
                    proc.kill()
                    out[i] = on_failure(items[i], f"timeout: over {timeout_s:g} s")
                else:
                    continue
                proc.join()
                conn.close()
                del active[i]
                bar.update(1)
    assert all(r is not _PENDING for r in out)  # every item answered, failed or timed out
    return out
