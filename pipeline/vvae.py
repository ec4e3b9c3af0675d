"""`lato2 train-vvae` and `lato2 eval-vvae` (logic in lato2.vvae.stage)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.common import (
    STAGE_ERRORS,
    CheckpointOpt,
    ParamsOpt,
    SplitOpt,
    StoreOpt,
    params_or_exit,
    run_stage,
)
from pipeline.ddp import relaunch_ddp


def _echo(stage: str, metrics: dict, out: Path) -> None:
    typer.echo(
        f"{stage}: {metrics['num_meshes']} meshes, vertex F1 {metrics['vertex_f1']:.4f}, "
        f"CD-L1 {metrics['cd_l1']:.6f} (no offset {metrics['cd_l1_no_offset']:.6f}) -> {out}"
    )


def train(
    store: StoreOpt = Path("build/samples"),
    out: Annotated[Path, typer.Option("--out", help="output directory")] = Path("build/vvae"),
    params: ParamsOpt = Path("params.yaml"),
) -> None:
    """Train the V-VAE (resumes from OUT/checkpoints/last); val metrics to OUT/metrics.json."""
    p = params_or_exit(params)
    relaunch_ddp(
        p.vvae.train,
        ["train-vvae", *["--store", str(store), "--out", str(out), "--params", str(params)]],
    )
    from lato2.vvae.stage import train_vvae  # lazy: the CLI starts fast

    metrics = run_stage("train-vvae", lambda: train_vvae(store, out, p))
    if metrics:
        _echo("train-vvae", metrics, out)


def evaluate(
    checkpoint: CheckpointOpt,
    store: StoreOpt,
    out: Annotated[Path, typer.Option("--out", help="metrics JSON file")],
    split: SplitOpt = None,
    params: ParamsOpt = Path("params.yaml"),
) -> None:
    """Encode and decode every mesh of STORE (or of one split); mean vertex scores to OUT."""
    p = params_or_exit(params)
    from lato2.nn.io import ModelIOError
    from lato2.vvae.stage import eval_vvae

    errors = (*STAGE_ERRORS, ModelIOError)
    metrics = run_stage("eval-vvae", lambda: eval_vvae(checkpoint, store, out, p, split), errors)
    _echo("eval-vvae", metrics, out)


def register(app: typer.Typer) -> None:
    app.command("train-vvae")(train)
    app.command("eval-vvae")(evaluate)
