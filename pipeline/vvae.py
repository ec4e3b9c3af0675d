"""`lato2 train-vvae` and `lato2 eval-vvae` (logic in lato2.vvae.stage)."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

import typer

from pipeline.common import CheckpointOpt, ParamsOpt, SplitOpt, StoreOpt
from pipeline.vae import MetricsOut, echo_metrics, evaluate_metrics, train_command

_echo = echo_metrics(
    "{num_meshes} meshes, vertex F1 {vertex_f1:.4f}, "
    "CD-L1 {cd_l1:.6f} (no offset {cd_l1_no_offset:.6f})"
)


def _stage() -> ModuleType:
    from lato2.vvae import stage

    return stage


train = train_command("vvae", "V-VAE", _echo, lambda *a: _stage().train_vvae(*a), __name__)


def evaluate(
    checkpoint: CheckpointOpt,
    store: StoreOpt,
    out: MetricsOut,
    split: SplitOpt = None,
    params: ParamsOpt = Path("params.yaml"),
) -> None:
    """Encode and decode every mesh of STORE (or of one split); mean vertex scores to OUT."""
    evaluate_metrics(
        "vvae", _echo, lambda *a: _stage().eval_vvae(*a), checkpoint, store, out, params, split
    )


def register(app: typer.Typer) -> None:
    app.command("train-vvae")(train)
    app.command("eval-vvae")(evaluate)
