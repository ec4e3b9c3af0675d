"""`lato2 train-tvae` and `lato2 eval-tvae` (logic in lato2.tvae.stage)."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType
from typing import Annotated

import typer

from pipeline.common import CheckpointOpt, ParamsOpt, SplitOpt, StoreOpt
from pipeline.vae import MetricsOut, echo_metrics, evaluate_metrics, train_command

_echo = echo_metrics(
    "{num_meshes} meshes, edge F1 {edge_f1:.4f}, face F1 {face_f1:.4f}, CD-L1 {cd_l1:.6f}"
)


def _stage() -> ModuleType:
    from lato2.tvae import stage

    return stage


train = train_command("tvae", "T-VAE", _echo, lambda *a: _stage().train_tvae(*a), __name__)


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
    evaluate_metrics(
        "tvae",
        _echo,
        lambda *a: _stage().eval_tvae(*a),
        checkpoint,
        store,
        out,
        params,
        split,
        latent_noise,
    )


def register(app: typer.Typer) -> None:
    app.command("train-tvae")(train)
    app.command("eval-tvae")(evaluate)
