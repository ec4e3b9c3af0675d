"""``lato2 ingest --executor dask``: every shard as a task, then the merge.

Each task is the job-array shard ``ingest_folder(..., i, n)`` with the stage's inner
``workers`` set to 1: the cluster is the parallelism, and the bytes do not depend on it.
Shards write ``meshes/<id>.obj`` and their shard manifests in place, as the job array does;
stale shard manifests are removed first, temporaries of killed tasks before the merge, and
the shard manifests after it. Paths are passed as given, so a worker runs in the driver's
folder (see `lato2.distributed.executor.same_folder`).
"""

from __future__ import annotations

import os
from functools import partial
from pathlib import Path

from lato2.config.executor import ExecutorConfig
from lato2.config.ingest import IngestConfig
from lato2.distributed.executor import (
    require_forkable_worker,
    run_shards,
    same_folder,
    sweep_partials,
)
from lato2.mesh.ingest import IngestError, ingest_folder, merge_shards
from lato2.mesh.manifest import MESHES

SHARD_MANIFEST_GLOB = "manifest.shard-*-of-*.csv"


def _ingest_task(
    cwd: str, src: str, out: str, cfg: IngestConfig, index: int, count: int
) -> dict | str:
    """One shard (with ``count == 1``, ``ingest_folder`` does the whole stage, merge included).
    The stage's own errors come back as their message, so the driver raises them as the local
    run does."""
    same_folder(cwd)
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
