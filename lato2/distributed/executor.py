"""Run a stage's N shards as tasks on a Dask ``distributed`` cluster.

The contract is the job-array one (``--shard-index I --shard-count N``, then a merge): a shard
function ``fn(i, n)`` writes its part of the output atomically and returns a small picklable
value. :func:`run_shards` submits one task per shard, waits for all of them and returns their
values in shard order; the caller merges. A worker that dies mid-shard is handled by the
scheduler: the task is rerun on another worker, up to ``distributed.scheduler.allowed-failures``
times (``ALLOWED_FAILURES`` for the local cluster), after which :class:`ShardError` names the
shard. Files a killed task left half-written are the hidden temporaries of
``lato2.utils.atomic``; :func:`sweep_partials` removes them before the merge.

Imports only the standard library and (lazily) ``distributed``, the optional ``dask`` extra.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import shutil
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from types import ModuleType
from typing import Any, TypeVar

R = TypeVar("R")
log = logging.getLogger(__name__)

ALLOWED_FAILURES = 2  # a shard whose worker died this many times is rerun once more, then fails
CONNECT_TIMEOUT_S = 30.0  # reaching a --scheduler
WORKER_WAIT_S = 120.0  # for a first worker to join a scheduler
DRAIN_TIMEOUT_S = 600.0  # after a failure: for shards still running to stop writing


class ExecutorError(RuntimeError):
    """The cluster could not be started or reached (or the dask extra is not installed)."""


class ShardError(RuntimeError):
    """One shard failed; the message names it. Nothing was merged."""


EXECUTOR_ERRORS: tuple[type[Exception], ...] = (ExecutorError, ShardError)


def _distributed() -> ModuleType:
    try:
        import distributed
    except ImportError:
        raise ExecutorError(
            'the dask executor needs the dask extra: pip install "lato2[dask]"'
        ) from None
    return distributed


@contextmanager
def local_cluster(workers: int, allowed_failures: int = ALLOWED_FAILURES) -> Iterator[str]:
    """A ``LocalCluster`` of ``workers`` single-threaded worker processes on 127.0.0.1.

    Yields the scheduler address. Workers are not daemonic (ingest forks one process per
    mesh inside a task), also when the nanny restarts one that died, so the setting is held
    for the cluster's whole life.
    """
    distributed = _distributed()
    import dask

    cfg = {
        "distributed.worker.daemon": False,
        "distributed.scheduler.allowed-failures": allowed_failures,
    }
    with dask.config.set(cfg), _bare_main():
        cluster = distributed.LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,  # and the scheduler's HTTP endpoints on a free local port
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
            silence_logs=logging.ERROR,
        )
        quiet = logging.getLogger("distributed")
        level = quiet.level
        quiet.setLevel(logging.ERROR)  # worker restarts and shutdown chatter
        try:
            yield cluster.scheduler_address
        finally:
            cluster.close()
            quiet.setLevel(level)


@contextmanager
def _bare_main() -> Iterator[None]:
    """Workers start by multiprocessing's spawn, which first re-imports the parent's
    ``__main__``: for the ``lato2`` command that is every stage module, torch included (seconds
    per worker). Tasks never need it, so while the cluster lives (the nanny also spawns a
    replacement for a worker that died) ``__main__`` is a bare module."""
    main = sys.modules.get("__main__")
    sys.modules["__main__"] = ModuleType("__main__")
    try:
        yield
    finally:
        if main is not None:
            sys.modules["__main__"] = main


def require_forkable_worker() -> None:
    """Raise in a task that runs in a daemonic worker process (which cannot fork)."""
    if mp.current_process().daemon:
        raise ExecutorError(
            "this dask worker is a daemonic process and cannot fork the per-mesh workers; "
            "start the workers with DASK_DISTRIBUTED__WORKER__DAEMON=False"
        )


def run_shards(
    fn: Callable[[int, int], R],
    count: int | None,
    *,
    stage: str,
    scheduler: str | None,
    workers: int,
) -> list[R]:
    """``[fn(i, n) for i in range(n)]``, one dask task per shard; results in shard order.

    ``scheduler`` None starts a :func:`local_cluster` of ``workers`` processes for the call.
    ``count`` None: one shard per worker thread of the cluster. A shard that raises, or whose
    worker died more often than the scheduler allows, raises :class:`ShardError` naming it,
    once the other shards have stopped.
    """
    distributed = _distributed()
    with ExitStack() as stack:
        address = scheduler or stack.enter_context(local_cluster(workers))
        try:
            client = stack.enter_context(
                distributed.Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
            )
        except (OSError, TimeoutError) as exc:
            raise ExecutorError(f"cannot reach the dask scheduler at {address}: {exc}") from None
        if count is None:
            try:
                client.wait_for_workers(1, timeout=WORKER_WAIT_S)
            except TimeoutError:
                raise ExecutorError(
                    f"no dask worker joined {address} within {WORKER_WAIT_S:g} s"
                ) from None
            count = max(1, sum(client.nthreads().values()))
        where = (
            f"the dask scheduler {address}"
            if scheduler
            else f"a local dask cluster ({workers} workers)"
        )
        log.info("%s: %d shards on %s", stage, count, where)
        return _submit_all(distributed, client, fn, count, stage)


def shard_key(stage: str, index: int, count: int, token: str) -> str:
    return f"lato2-{stage}-shard-{index:05d}-of-{count:05d}-{token}"


def _submit_all(
    distributed: ModuleType, client: Any, fn: Callable[[int, int], R], count: int, stage: str
) -> list[R]:
    token = uuid.uuid4().hex[:8]
    futures = [
        client.submit(fn, i, count, key=shard_key(stage, i, count, token), pure=False)
        for i in range(count)
    ]
    index = {f.key: i for i, f in enumerate(futures)}
    results: list[Any] = [None] * count
    failure: str | None = None
    for done, fut in enumerate(distributed.as_completed(futures, loop=client.loop), 1):
        i = index[fut.key]
        if fut.status == "finished":
            results[i] = fut.result()
            log.info("%s: shard %d of %d done (%d/%d)", stage, i, count, done, count)
            continue
        exc = fut.exception() if fut.status == "error" else None
        if isinstance(exc, distributed.KilledWorker):
            why = "its worker died while running it, too many times (KilledWorker)"
        elif exc is not None:
            why = " ".join(f"{type(exc).__name__}: {exc}".split())
        else:
            why = f"task {fut.status}"
        failure = f"{stage} shard {i} of {count} failed: {why}; nothing was merged"
        break
    if failure is not None:
        client.cancel(futures)
        _drain(client, {f.key for f in futures})
        raise ShardError(failure)
    return results


def _running_keys(dask_worker: Any) -> list[str]:
    """On a worker: the keys of tasks occupying a thread (cancelled ones included)."""
    return [str(ts.key) for ts in dask_worker.state.all_running_tasks]


def _drain(client: Any, keys: set[str]) -> None:
    """Wait until no worker runs any of ``keys``: a cancelled task keeps running to its end
    (the scheduler forgets it at once, the worker's thread does not), and must not write into
    a folder that the caller is about to remove."""
    deadline = time.monotonic() + DRAIN_TIMEOUT_S
    while time.monotonic() < deadline:
        try:
            running = {k for ks in client.run(_running_keys).values() for k in ks}
        except OSError:  # the scheduler went away: nothing of ours runs any more
            return
        if not running & keys:
            return
        time.sleep(0.2)


def sweep_partials(folder: str | Path) -> list[str]:
    """Remove hidden entries of ``folder``: the temporaries of atomic writes that a killed
    task left behind (``lato2.utils.atomic`` names them ``.<name>.<random>``). Returns their
    names. Only for folders whose real entries are never hidden (mesh ids, shard numbers)."""
    folder = Path(folder)
    gone = []
    for p in sorted(folder.glob(".*")) if folder.is_dir() else []:
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)
        gone.append(p.name)
    if gone:
        log.info("removed %d partial file(s) of killed tasks in %s", len(gone), folder)
    return gone


def same_folder(cwd: str) -> None:
    if os.getcwd() != cwd:
        raise ExecutorError(
            f"this dask worker runs in {os.getcwd()}, not in the project folder {cwd}; "
            "start the workers there (paths are passed as given)"
        )
