"""`lato2 train-tvae` and `lato2 eval-tvae` (logic in lato2.tvae.stage)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.common import CheckpointOpt, ParamsOpt, SplitOpt, StoreOpt
from pipeline.vae import MetricsOut, OutDirOpt, evaluate_metrics, train_stage


def _echo(stage: str, metrics: dict, out: Path) -> None:
    typer.echo(
        f"{stage}: {metrics['num_meshes']} meshes, edge F1 {metrics['edge_f1']:.4f}, "
        f"face F1 {metrics['face_f1']:.4f}, CD-L1 {metrics['cd_l1']:.6f} -> {out}"
    )


def _train(*args: object) -> dict:
    from lato2.tvae.stage import train_tvae

    return train_tvae(*args)  # type: ignore[arg-type]


def _eval(*args: object) -> dict:
    from lato2.tvae.stage import eval_tvae

    return eval_tvae(*args)  # type: ignore[arg-type]


def train(
    store: StoreOpt = Path("build/samples"),
    out: OutDirOpt = Path("build/tvae"),
    params: ParamsOpt = Path("params.yaml"),
) -> None:
    """Train the T-VAE (resumes from OUT/checkpoints/last); val scores to OUT/scores.json."""
    train_stage("tvae", _echo, _train, store, out, params)


def evaluate(
    checkpoint: CheckpointOpt,
    store: StoreOpt,
    out: MetricsOut,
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
    evaluate_metrics("tvae", _echo, _eval, checkpoint, store, out, params, split, latent_noise)


def register(app: typer.Typer) -> None:
    app.command("train-tvae")(train)
    app.command("eval-tvae")(evaluate)
