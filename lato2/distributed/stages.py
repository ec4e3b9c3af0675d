"""``ingest`` and ``sample`` on a Dask cluster: every shard as a task, then the merge.

Each task is the job-array shard (``ingest_folder(..., i, n)`` / ``sample_folders(...,
shard=(i, n))``) with the stage's inner ``workers`` set to 1: the cluster is the parallelism.
Bytes do not depend on the worker or shard count, so the result equals the local run's.

Paths are passed exactly as given (the store records its ``--src`` folders as written), so a
worker must run in the driver's folder: true for the local cluster; on a real cluster, start
the workers in the project folder on a filesystem that every machine mounts at the same path.

- ``ingest``: shards write ``meshes/<id>.obj`` and their shard manifests in place, as the job
  array does; stale shard manifests are removed first, temporaries of killed tasks before
  the merge, and the shard manifests after it.
- ``sample``: the store is built in a temporary sibling folder and renamed into place only
  after the merge, as the local run does, so a failed run leaves the old store untouched.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from functools import partial
from pathlib import Path
from typing import Any

from lato2.config import Params
from lato2.config.executor import ExecutorConfig
from lato2.config.ingest import IngestConfig
from lato2.data.sources import list_sources
from lato2.data.store_index import PART_GLOB, merge_store
from lato2.data.store_write import sample_folders
from lato2.distributed.executor import (
    ExecutorError,
    require_forkable_worker,
    run_shards,
    sweep_partials,
)
from lato2.mesh.ingest import IngestError, ingest_folder, merge_shards
from lato2.mesh.manifest import MESHES
from lato2.utils.atomic import atomic_path

SHARD_MANIFEST_GLOB = "manifest.shard-*-of-*.csv"


def _same_folder(cwd: str) -> None:
    if os.getcwd() != cwd:
        raise ExecutorError(
            f"this dask worker runs in {os.getcwd()}, not in the project folder {cwd}; "
            "start the workers there (paths are passed as given)"
        )


def _ingest_task(
    cwd: str, src: str, out: str, cfg: IngestConfig, index: int, count: int
) -> dict | str:
    """One shard (with ``count == 1``, ``ingest_folder`` does the whole stage, merge included).
    The stage's own errors come back as their message, so the driver raises them as the local
    run does."""
    _same_folder(cwd)
    require_forkable_worker()
    try:
        return ingest_folder(src, out, cfg, index, count)
    except IngestError as exc:
        return str(exc)


def ingest_on_cluster(
    src: str | Path, out: str | Path, cfg: IngestConfig, ex: ExecutorConfig
) -> dict:
    """``lato2 ingest --executor dask``: the summary, as ``ingest_folder`` returns it."""
    src, out = Path(src), Path(out)
    if not src.is_dir():
        raise IngestError(f"source folder not found: {src}")
    out.mkdir(parents=True, exist_ok=True)
    for p in out.glob(SHARD_MANIFEST_GLOB):  # an earlier run's: the merge wants one count
        p.unlink()
    one = cfg.model_copy(update={"workers": 1})
    task = partial(_ingest_task, os.getcwd(), str(src), str(out), one)
    try:
        results = run_shards(
            task, ex.shard_count, stage="ingest", scheduler=ex.scheduler, workers=cfg.workers
        )
        sweep_partials(out / MESHES)
        if failed := next((r for r in results if isinstance(r, str)), None):
            raise IngestError(failed)
        return results[0] if len(results) == 1 else merge_shards(out, cfg)
    finally:
        for p in out.glob(SHARD_MANIFEST_GLOB):
            p.unlink()


def _sample_task(
    cwd: str, srcs: Sequence[str], out: str, params: Params, index: int, count: int
) -> int:
    _same_folder(cwd)
    sample_folders(srcs, out, params, shard=(index, count))
    return index


def sample_on_cluster(
    srcs: Sequence[str | Path], out: str | Path, params: Params, ex: ExecutorConfig
) -> dict[str, Any]:
    """``lato2 sample --executor dask``: the summary, as ``sample_folders`` returns it."""
    srcs = [str(s) for s in srcs]
    if not list_sources(srcs):
        raise ValueError(f"no mesh with status ok in {srcs}")
    one = params.model_copy(update={"sample": params.sample.model_copy(update={"workers": 1})})
    with atomic_path(out) as tmp:
        task = partial(_sample_task, os.getcwd(), srcs, str(tmp), one)
        run_shards(
            task,
            ex.shard_count,
            stage="sample",
            scheduler=ex.scheduler,
            workers=params.sample.workers,
        )
        sweep_partials(tmp / "shards")
        summary = merge_store(tmp)
        for p in tmp.glob(PART_GLOB):
            p.unlink()
        return summary
