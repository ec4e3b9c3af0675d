"""``lato2 ingest`` and ``lato2 ingest-merge``: argument parsing only (logic in lato2.mesh.ingest)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.common import ParamsOpt, ShardCountOpt, ShardIndexOpt, params_or_exit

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
    shard_index: ShardIndexOpt = 0,
    shard_count: ShardCountOpt = 1,
) -> None:
    """Clean and normalise every mesh under SRC into OUT/meshes, with a manifest."""
    from lato2.mesh.ingest import IngestError, ingest_folder

    cfg = params_or_exit(params).ingest
    try:
        _report(ingest_folder(src, out, cfg, shard_index, shard_count))
    except IngestError as exc:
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
