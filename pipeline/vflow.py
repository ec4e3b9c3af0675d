"""`lato2 train-vflow` (logic in lato2.vflow.stage)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.common import STAGE_ERRORS, ParamsOpt, StoreOpt, params_or_exit, run_stage
from pipeline.ddp import relaunch_ddp


def _errors() -> tuple[type[Exception], ...]:
    from lato2.nn.io import ModelIOError

    return (*STAGE_ERRORS, ModelIOError)


def train(
    latents: Annotated[Path, typer.Option("--latents", help="latent store")] = Path(
        "build/latents"
    ),
    store: StoreOpt = Path("build/samples"),
    vvae: Annotated[Path, typer.Option("--vvae", help="V-VAE model directory")] = Path(
        "build/vvae"
    ),
    out: Annotated[Path, typer.Option("--out", help="output directory")] = Path("build/vflow"),
    params: ParamsOpt = Path("params.yaml"),
) -> None:
    """Train the V-Flow on cached V-VAE latents (point structure S); val scores to
    OUT/scores.json."""
    from lato2.vflow.stage import train_vflow

    p = params_or_exit(params)
    argv = ["--latents", str(latents), "--store", str(store), "--vvae", str(vvae)]
    relaunch_ddp(p.vflow.train, ["train-vflow", *argv, "--out", str(out), "--params", str(params)])
    m = run_stage("train-vflow", lambda: train_vflow(latents, store, vvae, out, p), _errors())
    if m:
        typer.echo(
            f"train-vflow: {m['num_meshes']} val meshes, vertex F1 {m['vertex_f1']:.4f}, "
            f"count error (median) {m['count_rel_err_median']:.3f} -> {out}"
        )


def register(app: typer.Typer) -> None:
    app.command("train-vflow")(train)
