"""Shared option types and error handling for the stage commands."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from lato2.config import Params, ParamsError, load_params

ParamsOpt = Annotated[Path, typer.Option("--params", help="params file (see params.yaml)")]
ShardIndexOpt = Annotated[int, typer.Option("--shard-index", min=0, help="this job's shard")]
ShardCountOpt = Annotated[int, typer.Option("--shard-count", min=1, help="number of jobs")]


def params_or_exit(path: Path) -> Params:
    """Validate params before any work starts; a bad value exits 2 with the dotted key."""
    try:
        return load_params(path)
    except ParamsError as exc:
        typer.secho(str(exc), err=True, fg=typer.colors.RED)
        raise typer.Exit(2) from None


StoreOpt = Annotated[Path, typer.Option("--store", help="sample store directory")]


def fail(stage: str, exc: Exception) -> typer.Exit:
    """Print a stage's error in red; the caller raises the returned exit (code 1)."""
    typer.secho(f"{stage}: {exc}", err=True, fg=typer.colors.RED)
    return typer.Exit(1)
