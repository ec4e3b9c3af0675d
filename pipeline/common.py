"""Shared option types and error handling for the stage commands."""

from __future__ import annotations

import logging
from collections.abc import Callable
from enum import Enum
from pathlib import Path
from typing import Annotated, TypeVar

import typer

from lato2.config import Params, ParamsError, load_params
from lato2.config.executor import ExecutorConfig

ParamsOpt = Annotated[Path, typer.Option("--params", help="params file (see params.yaml)")]
ShardIndexOpt = Annotated[
    int | None,
    typer.Option("--shard-index", min=0, help="this job's shard (job arrays; default 0)"),
]
ShardCountOpt = Annotated[
    int | None,
    typer.Option(
        "--shard-count",
        min=1,
        help="number of jobs (default 1); with --executor dask, of tasks "
        "(default executor.shard_count, else one per worker thread)",
    ),
]


class Executor(str, Enum):
    local = "local"
    dask = "dask"


ExecutorOpt = Annotated[
    Executor | None,
    typer.Option(
        "--executor",
        help="local: this process (or one job of --shard-count); dask: every shard as a "
        "task on a Dask cluster, then the merge (default: params executor.kind)",
    ),
]
SchedulerOpt = Annotated[
    str | None,
    typer.Option(
        "--scheduler",
        help="dask scheduler address, e.g. tcp://host:8786 (default: params "
        "executor.scheduler; none: a local cluster of <stage>.workers processes)",
    ),
]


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


def executor_or_exit(
    p: Params,
    executor: Executor | None,
    scheduler: str | None,
    shard_index: int | None,
    shard_count: int | None,
) -> ExecutorConfig:
    """The executor settings: the options over params' ``executor`` section. Options that do
    not fit the executor exit 2."""
    kind = executor.value if executor is not None else p.executor.kind
    bad = None
    if kind == "local" and scheduler is not None:
        bad = "--scheduler needs --executor dask"
    elif kind == "dask" and shard_index is not None:
        bad = "--shard-index is for job arrays (--executor local); --executor dask runs every shard"
    if bad:
        typer.secho(bad, err=True, fg=typer.colors.RED)
        raise typer.Exit(2)
    if kind == "local":
        return ExecutorConfig(kind="local")
    update = {"kind": "dask", "scheduler": scheduler or p.executor.scheduler}
    if shard_count is not None:
        update["shard_count"] = shard_count
    return p.executor.model_copy(update=update)
