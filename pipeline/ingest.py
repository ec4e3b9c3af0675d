"""``lato2 ingest`` and ``lato2 ingest-merge``: argument parsing only (logic in lato2.mesh.ingest)."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Annotated

import typer

from pipeline.common import (
    ExecutorOpt,
    ParamsOpt,
    SchedulerOpt,
    ShardCountOpt,
    ShardIndexOpt,
    executor_or_exit,
    params_or_exit,
)

SrcOpt = Annotated[Path, typer.Option("--src", help="folder of meshes (searched recursively)")]
OutOpt = Annotated[Path, typer.Option("--out", help="output folder")]


def _report(summary: dict) -> None:
    typer.echo(
        f"ingest: {summary['num_ok']} ok, {summary['num_rejected']} rejected "
        f"{summary['rejected']} of {summary['num_inputs']} inputs"
    )


def ingest(
    src: SrcOpt = Path("data/raw"),
    out: OutOpt = Path("build/ingest"),
    params: ParamsOpt = Path("params.yaml"),
    shard_index: ShardIndexOpt = None,
    shard_count: ShardCountOpt = None,
    executor: ExecutorOpt = None,
    scheduler: SchedulerOpt = None,
) -> None:
    """Clean and normalise every mesh under SRC into OUT/meshes, with a manifest.

    With --executor dask, every shard runs as a task on a Dask cluster, then the merge.
    """
    from lato2.distributed.executor import EXECUTOR_ERRORS
    from lato2.mesh.ingest import IngestError, ingest_folder

    p = params_or_exit(params)
    ex = executor_or_exit(p, executor, scheduler, shard_index, shard_count)
    cfg = p.ingest
    try:
        if ex.kind == "dask":
            logging.basicConfig(level=logging.INFO, format="%(message)s")
            from lato2.distributed.ingest import ingest_on_cluster

            _report(ingest_on_cluster(src, out, cfg, ex))
        else:
            _report(ingest_folder(src, out, cfg, shard_index or 0, shard_count or 1))
    except (IngestError, *EXECUTOR_ERRORS) as exc:
        typer.secho(f"ingest failed: {exc}", err=True, fg=typer.colors.RED)
        raise typer.Exit(1) from None


def ingest_merge(
    out: OutOpt = Path("build/ingest"),
    params: ParamsOpt = Path("params.yaml"),
) -> None:
    """Merge OUT/manifest.shard-*.csv (from sharded ingest runs) into OUT/manifest.csv."""
    from lato2.mesh.ingest import IngestError, merge_shards

    cfg = params_or_exit(params).ingest
    try:
        _report(merge_shards(out, cfg))
    except IngestError as exc:
        typer.secho(f"ingest-merge failed: {exc}", err=True, fg=typer.colors.RED)
        raise typer.Exit(1) from None


def register(app: typer.Typer) -> None:
    app.command("ingest")(ingest)
    app.command("ingest-merge")(ingest_merge)
