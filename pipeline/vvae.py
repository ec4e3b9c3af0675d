"""`lato2 train-vvae` and `lato2 eval-vvae` (logic in lato2.vvae.stage)."""

from __future__ import annotations

from pathlib import Path

import typer

from pipeline.common import CheckpointOpt, ParamsOpt, SplitOpt, StoreOpt
from pipeline.vae import MetricsOut, OutDirOpt, evaluate_metrics, train_stage


def _echo(stage: str, metrics: dict, out: Path) -> None:
    typer.echo(
        f"{stage}: {metrics['num_meshes']} meshes, vertex F1 {metrics['vertex_f1']:.4f}, "
        f"CD-L1 {metrics['cd_l1']:.6f} (no offset {metrics['cd_l1_no_offset']:.6f}) -> {out}"
    )


def _train(*args: object) -> dict:
    from lato2.vvae.stage import train_vvae

    return train_vvae(*args)  # type: ignore[arg-type]


def _eval(*args: object) -> dict:
    from lato2.vvae.stage import eval_vvae

    return eval_vvae(*args)  # type: ignore[arg-type]


def train(
    store: StoreOpt = Path("build/samples"),
    out: OutDirOpt = Path("build/vvae"),
    params: ParamsOpt = Path("params.yaml"),
) -> None:
    """Train the V-VAE (resumes from OUT/checkpoints/last); val scores to OUT/scores.json."""
    train_stage("vvae", _echo, _train, store, out, params)


def evaluate(
    checkpoint: CheckpointOpt,
    store: StoreOpt,
    out: MetricsOut,
    split: SplitOpt = None,
    params: ParamsOpt = Path("params.yaml"),
) -> None:
    """Encode and decode every mesh of STORE (or of one split); mean vertex scores to OUT."""
    evaluate_metrics("vvae", _echo, _eval, checkpoint, store, out, params, split)


def register(app: typer.Typer) -> None:
    app.command("train-vvae")(train)
    app.command("eval-vvae")(evaluate)
