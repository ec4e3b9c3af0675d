"""`lato2 cache-latents` (logic in lato2.latents.stage)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.common import STAGE_ERRORS, ParamsOpt, StoreOpt, params_or_exit, run_stage


def cache(
    store: StoreOpt = Path("build/samples"),
    vvae: Annotated[Path, typer.Option("--vvae", help="V-VAE model directory")] = Path(
        "build/vvae"
    ),
    tvae: Annotated[Path, typer.Option("--tvae", help="T-VAE model directory")] = Path(
        "build/tvae"
    ),
    out: Annotated[Path, typer.Option("--out", help="latent store directory")] = Path(
        "build/latents"
    ),
    params: ParamsOpt = Path("params.yaml"),
) -> None:
    """Both VAEs' posterior means of every mesh of STORE into a latent store at OUT."""
    from lato2.latents.stage import cache_latents
    from lato2.nn.io import ModelIOError

    p = params_or_exit(params)
    s = run_stage(
        "cache-latents",
        lambda: cache_latents(store, vvae, tvae, out, p),
        (*STAGE_ERRORS, ModelIOError),
    )
    typer.echo(
        f"cache-latents: {s['meshes']} meshes ({s['missing_tvae']} without a T-VAE latent) -> {out}"
    )


def register(app: typer.Typer) -> None:
    app.command("cache-latents")(cache)
