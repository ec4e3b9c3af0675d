"""`lato2 train-tflow`, `lato2 eval-tflow` and `lato2 connect` (logic in lato2.tflow.stage)."""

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

TVAEOpt = Annotated[Path, typer.Option("--tvae", help="T-VAE model directory (its decoder)")]
StepsOpt = Annotated[int | None, typer.Option("--steps", min=1, help="sampler steps")]
SeedOpt = Annotated[int | None, typer.Option("--seed", min=0, help="sampling seed")]


def _errors() -> tuple[type[Exception], ...]:
    from lato2.mesh.io import MeshFormatError
    from lato2.nn.io import ModelIOError

    return (*STAGE_ERRORS, ModelIOError, MeshFormatError)


def _echo(stage: str, m: dict, out: Path) -> None:
    typer.echo(
        f"{stage}: {m['num_meshes']} meshes, edge F1 {m['edge_f1']:.4f}, face F1 "
        f"{m['face_f1']:.4f}, CD-L1 {m['cd_l1']:.6f} -> {out}"
    )


def train(
    latents: Annotated[Path, typer.Option("--latents", help="latent store")] = Path(
        "build/latents"
    ),
    store: StoreOpt = Path("build/samples"),
    tvae: TVAEOpt = Path("build/tvae"),
    out: Annotated[Path, typer.Option("--out", help="output directory")] = Path("build/tflow"),
    params: ParamsOpt = Path("params.yaml"),
) -> None:
    """Train the T-Flow on cached T-VAE latents; val scores (GT vertices) to OUT/scores.json."""
    from lato2.tflow.stage import train_tflow

    p = params_or_exit(params)
    argv = ["--latents", str(latents), "--store", str(store), "--tvae", str(tvae)]
    relaunch_ddp(p.tflow.train, ["train-tflow", *argv, "--out", str(out), "--params", str(params)])
    m = run_stage("train-tflow", lambda: train_tflow(latents, store, tvae, out, p), _errors())
    if m:
        _echo("train-tflow", m, out)


def evaluate(
    store: StoreOpt,
    out: Annotated[Path, typer.Option("--out", help="metrics JSON file")],
    checkpoint: CheckpointOpt = Path("build/tflow"),
    split: SplitOpt = None,
    params: ParamsOpt = Path("params.yaml"),
    tvae: TVAEOpt = Path("build/tvae"),
    geometry: Annotated[
        bool, typer.Option("--geometry/--no-geometry", help="c_g from the store, or the null token")
    ] = True,
    steps: StepsOpt = None,
    seed: SeedOpt = None,
    vertices: Annotated[
        str, typer.Option("--vertices", help="gt (true vertices) or vvae (its reconstruction)")
    ] = "gt",
    vvae: Annotated[Path, typer.Option("--vvae", help="V-VAE model directory")] = Path(
        "build/vvae"
    ),
) -> None:
    """T-Flow + T-VAE decoder on any store, from the true or the V-VAE's vertices; mean scores
    to OUT."""
    from lato2.tflow.stage import eval_tflow

    p = params_or_exit(params)
    if vertices not in ("gt", "vvae"):
        typer.secho(f"eval-tflow: --vertices must be gt or vvae, got {vertices!r}", err=True)
        raise typer.Exit(2)
    vdir = vvae if vertices == "vvae" else None
    m = run_stage(
        "eval-tflow",
        lambda: eval_tflow(checkpoint, store, out, p, tvae, split, geometry, steps, seed, vdir),
        _errors(),
    )
    _echo("eval-tflow", m, out)


def anchor(
    method: Annotated[str, typer.Option("--method", help="knn4 or bpa (ball pivoting)")],
    store: StoreOpt,
    out: Annotated[Path, typer.Option("--out", help="metrics JSON file")],
    split: SplitOpt = None,
    params: ParamsOpt = Path("params.yaml"),
) -> None:
    """A classical connectivity anchor from the true vertices alone; mean scores to OUT."""
    from lato2.tflow.stage import eval_anchor

    p = params_or_exit(params)
    m = run_stage("eval-anchor", lambda: eval_anchor(method, store, out, p, split), _errors())
    _echo(f"eval-anchor {method}", m, out)


def connect(
    vertices: Annotated[Path, typer.Option("--vertices", help="PLY, OBJ, XYZ or NPY vertex set")],
    out: Annotated[Path, typer.Option("--out", help="mesh file: OBJ (polygons), PLY or GLB")],
    tflow: Annotated[Path, typer.Option("--tflow", help="T-Flow model directory")] = Path(
        "build/tflow"
    ),
    tvae: TVAEOpt = Path("build/tvae"),
    params: ParamsOpt = Path("params.yaml"),
    steps: StepsOpt = None,
    seed: SeedOpt = None,
) -> None:
    """A polygon mesh for any vertex set: the vertices are normalised into the model's frame,
    connected, and the mesh is mapped back to their frame."""
    from lato2.tflow.connect import connect_file

    p = params_or_exit(params)

    def work() -> tuple[int, int]:
        return connect_file(vertices, out, tflow, tvae, p, steps, seed)

    nv, nf = run_stage("connect", work, _errors())
    typer.echo(f"connect: {nv} vertices, {nf} faces -> {out}")


def register(app: typer.Typer) -> None:
    app.command("train-tflow")(train)
    app.command("eval-tflow")(evaluate)
    app.command("eval-anchor")(anchor)
    app.command("connect")(connect)
