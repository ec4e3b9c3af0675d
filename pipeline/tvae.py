"""`lato2 train-tvae` and `lato2 eval-tvae` (logic in lato2.tvae.stage)."""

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
        f"{stage}: {metrics['num_meshes']} meshes, edge F1 {metrics['edge_f1']:.4f}, "
        f"face F1 {metrics['face_f1']:.4f}, CD-L1 {metrics['cd_l1']:.6f} -> {out}"
    )


def train(
    store: StoreOpt = Path("build/samples"),
    out: Annotated[Path, typer.Option("--out", help="output directory")] = Path("build/tvae"),
    params: ParamsOpt = Path("params.yaml"),
) -> None:
    """Train the T-VAE (resumes from OUT/checkpoints/last); val metrics to OUT/metrics.json."""
    p = params_or_exit(params)
    relaunch_ddp(
        p.tvae.train,
        ["train-tvae", *["--store", str(store), "--out", str(out), "--params", str(params)]],
    )
    from lato2.tvae.stage import train_tvae  # lazy: the CLI starts fast

    metrics = run_stage("train-tvae", lambda: train_tvae(store, out, p))
    if metrics:
        _echo("train-tvae", metrics, out)


def evaluate(
    checkpoint: CheckpointOpt,
    store: StoreOpt,
    out: Annotated[Path, typer.Option("--out", help="metrics JSON file")],
    split: SplitOpt = None,
    params: ParamsOpt = Path("params.yaml"),
    latent_noise: Annotated[
        float,
        typer.Option("--latent-noise", min=0.0, help="decode mu + S * std * eps (robustness)"),
    ] = 0.0,
) -> None:
    """Reconstruct every mesh of STORE from its true vertices; mean scores to OUT.

    The model's own config sets the decoding (threshold, pair mode); PARAMS gives face
    recovery (topo), metrics.num_points and the seed of the surface samples."""
    p = params_or_exit(params)
    from lato2.nn.io import ModelIOError
    from lato2.tvae.stage import eval_tvae

    errors = (*STAGE_ERRORS, ModelIOError)
    metrics = run_stage(
        "eval-tvae", lambda: eval_tvae(checkpoint, store, out, p, split, latent_noise), errors
    )
    _echo("eval-tvae", metrics, out)


def register(app: typer.Typer) -> None:
    app.command("train-tvae")(train)
    app.command("eval-tvae")(evaluate)
