"""Shared option types and error handling for the stage commands."""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, TypeVar

import typer

from lato2.config import Params, ParamsError, load_params
from lato2.config.train import TrainConfig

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
CheckpointOpt = Annotated[
    Path, typer.Option("--checkpoint", help="model directory (model.json + .safetensors)")
]
SplitOpt = Annotated[
    str | None, typer.Option("--split", help="train, val or test (default: all meshes)")
]


T = TypeVar("T")
STAGE_ERRORS: tuple[type[Exception], ...] = (ValueError, FileNotFoundError)


def run_stage(
    stage: str, fn: Callable[[], T], errors: tuple[type[Exception], ...] = STAGE_ERRORS
) -> T:
    """Run one stage's work with its INFO log lines shown; an expected error prints in red
    and exits 1 (a bug still raises with its traceback)."""
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        return fn()
    except errors as exc:
        typer.secho(f"{stage}: {exc}", err=True, fg=typer.colors.RED)
        raise typer.Exit(1) from None


def relaunch_ddp(train: TrainConfig, argv: list[str]) -> None:
    """With ``train.procs`` > 1 (0: every core), run this command again under torchrun and
    exit with its status; return when this process should train itself."""
    from lato2.train.launch import relaunch

    code = relaunch(train.procs, train.device, "pipeline.cli", argv)
    if code is not None:
        raise typer.Exit(code)
