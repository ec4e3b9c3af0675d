"""`lato2 sample` and `lato2 sample-merge` (logic in lato2.data.store_write / store_index)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.common import (
    STAGE_ERRORS,
    ExecutorOpt,
    ParamsOpt,
    SchedulerOpt,
    ShardCountOpt,
    ShardIndexOpt,
    executor_or_exit,
    params_or_exit,
    run_stage,
)

SrcOpt = Annotated[
    list[Path], typer.Option("--src", help="ingest/synth output folder (repeatable)")
]
StoreOpt = Annotated[Path, typer.Option("--out", help="sample store directory")]
DEFAULT_SRCS = [Path("build/ingest"), Path("build/synth")]


def _echo_summary(out: Path, summary: dict) -> None:
    split = ", ".join(f"{k} {v}" for k, v in summary["split"].items())
    typer.echo(
        f"sample: {summary['num_meshes']} meshes ({summary['num_rejected']} rejected), "
        f"{summary['num_points']} points, mean collisions {summary['mean_collisions']:.2f}, "
        f"{split} -> {out}"
    )


def sample(
    src: SrcOpt = DEFAULT_SRCS,
    out: StoreOpt = Path("build/samples"),
    params: ParamsOpt = Path("params.yaml"),
    shard_index: ShardIndexOpt = None,
    shard_count: ShardCountOpt = None,
    executor: ExecutorOpt = None,
    scheduler: SchedulerOpt = None,
) -> None:
    """Cluster, VDF-sample and store every ok mesh of the --src folders.

    With --shard-count N > 1, job --shard-index I writes store shards k with k % N == I;
    run `lato2 sample-merge --out STORE` once every job has finished. With --executor dask,
    every shard runs as a task on a Dask cluster, then the merge.
    """
    from lato2.data.store_write import sample_folders  # lazy: the CLI starts fast

    p = params_or_exit(params)
    ex = executor_or_exit(p, executor, scheduler, shard_index, shard_count)
    if ex.kind == "dask":
        from lato2.distributed.executor import EXECUTOR_ERRORS
        from lato2.distributed.sample import sample_on_cluster

        summary = run_stage(
            "sample", lambda: sample_on_cluster(src, out, p, ex), STAGE_ERRORS + EXECUTOR_ERRORS
        )
        _echo_summary(out, summary)
        return
    index, count = shard_index or 0, shard_count or 1
    shard = None if count == 1 and index == 0 else (index, count)
    summary = run_stage("sample", lambda: sample_folders(src, out, p, shard=shard))
    if summary is None:
        typer.echo(f"sample: job {index}/{count} done -> {out}")
    else:
        _echo_summary(out, summary)


def sample_merge(out: StoreOpt = Path("build/samples")) -> None:
    """Write index.json, manifest.csv, summary.json and report.json from the partial indexes."""
    from lato2.data.store_index import merge_store

    summary = run_stage("sample", lambda: merge_store(out))
    _echo_summary(out, summary)


def register(app: typer.Typer) -> None:
    app.command("sample")(sample)
    app.command("sample-merge")(sample_merge)
