"""``lato2 sample --executor dask``: every shard as a task, then the merge.

Each task is the job-array shard ``sample_folders(..., shard=(i, n))`` with the stage's inner
``workers`` set to 1. The store is built in a temporary sibling folder and renamed into place
only after the merge, as the local run does, so a failed run leaves the old store untouched.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from functools import partial
from pathlib import Path
from typing import Any

from lato2.config import Params
from lato2.config.executor import ExecutorConfig
from lato2.data.sources import list_sources
from lato2.data.store_index import PART_GLOB, merge_store
from lato2.data.store_write import sample_folders
from lato2.distributed.executor import run_shards, same_folder, sweep_partials
from lato2.utils.atomic import atomic_path


def _sample_task(
    cwd: str, srcs: Sequence[str], out: str, params: Params, index: int, count: int
) -> int:
    same_folder(cwd)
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
