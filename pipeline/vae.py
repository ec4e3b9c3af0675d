"""The commands both VAE families share: `lato2 train-vvae|train-tvae` (a sample store in,
a model directory out, DDP relaunch) and `lato2 eval-vvae|eval-tvae`. One implementation;
the family modules give the names, the echo line and the stage calls (each importing its
stage module inside, so that the CLI starts fast and `tests/test_dvc_deps.py` sees it)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from pipeline.common import (
    STAGE_ERRORS,
    ParamsOpt,
    StoreOpt,
    params_or_exit,
    run_stage,
)
from pipeline.ddp import relaunch_ddp

Echo = Callable[[str, dict, Path], None]
MetricsOut = Annotated[Path, typer.Option("--out", help="metrics JSON file")]


OutDirOpt = Annotated[Path, typer.Option("--out", help="output directory")]


def echo_metrics(line: str) -> Echo:
    """The echo of a family's commands: ``<stage>: <line> -> <out>``, ``line`` a format string
    over the metrics (e.g. ``"{num_meshes} meshes, CD-L1 {cd_l1:.6f}"``)."""

    def echo(stage: str, metrics: dict, out: Path) -> None:
        typer.echo(f"{stage}: {line.format(**metrics)} -> {out}")

    return echo


def train_command(
    family: str, model: str, echo: Echo, run: Callable[..., dict], module: str
) -> Callable[..., None]:
    """The ``train-<family>`` command (default OUT ``build/<family>``). ``module`` is the
    family's command module: typer and tests/test_dvc_deps.py read the command's module, and
    the stage import that ``run`` makes lies there."""

    def train(
        store: StoreOpt = Path("build/samples"),
        out: OutDirOpt = Path(f"build/{family}"),
        params: ParamsOpt = Path("params.yaml"),
    ) -> None:
        train_stage(family, echo, run, store, out, params)

    train.__doc__ = (
        f"Train the {model} (resumes from OUT/checkpoints/last); val scores to OUT/scores.json."
    )
    train.__module__ = module
    return train


def train_stage(
    family: str, echo: Echo, run: Callable[..., dict], store: Path, out: Path, params: Path
) -> None:
    """The body of ``train-<family>``: relaunch under torchrun when the family's
    ``train.procs`` asks for it, then ``run(store, out, params)`` (the val metrics; empty on
    DDP ranks other than 0) and the echo."""
    p = params_or_exit(params)
    stage = f"train-{family}"
    relaunch_ddp(
        getattr(p, family).train,
        [stage, *["--store", str(store), "--out", str(out), "--params", str(params)]],
    )
    metrics = run_stage(stage, lambda: run(store, out, p))
    if metrics:
        echo(stage, metrics, out)


def evaluate_metrics(
    family: str, echo: Echo, run: Callable[..., dict], checkpoint: Path, store: Path,
    out: Path, params: Path, *args: Any,
) -> None:  # fmt: skip
    """The body of ``eval-<family>``: ``run(checkpoint, store, out, params, *args)``, its
    errors as one line, then the echo."""
    from lato2.nn.io import ModelIOError

    p = params_or_exit(params)
    stage = f"eval-{family}"
    metrics = run_stage(
        stage, lambda: run(checkpoint, store, out, p, *args), (*STAGE_ERRORS, ModelIOError)
    )
    echo(stage, metrics, out)


__all__ = [
    "MetricsOut",
    "OutDirOpt",
    "echo_metrics",
    "evaluate_metrics",
    "train_command",
    "train_stage",
]
