"""`lato2 generate`, `lato2 eval-generate` and `lato2 evaluate` (logic in lato2.generate)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.common import STAGE_ERRORS, ParamsOpt, StoreOpt, params_or_exit, run_stage

ModelsOpt = Annotated[
    Path, typer.Option("--models", help="folder holding vvae/, tvae/, vflow/ and tflow/")
]
StepsOpt = Annotated[int | None, typer.Option("--steps", min=1, help="V-Flow sampler steps")]
SeedOpt = Annotated[int | None, typer.Option("--seed", min=0, help="sampling seed")]
CfgOpt = Annotated[float | None, typer.Option("--cfg", min=0.0, help="CFG weight w")]


def _errors() -> tuple[type[Exception], ...]:
    from lato2.mesh.io import MeshFormatError
    from lato2.nn.io import ModelIOError

    return (*STAGE_ERRORS, ModelIOError, MeshFormatError)


def generate(
    condition: Annotated[
        Path,
        typer.Option(
            "--condition", help="point cloud (PLY, XYZ, NPY) or mesh (OBJ, PLY, GLB, STL)"
        ),
    ],
    num_vertices: Annotated[int, typer.Option("--num-vertices", help="vertices to generate")],
    out: Annotated[Path, typer.Option("--out", help="mesh file: OBJ (polygons), PLY or GLB")],
    models: ModelsOpt = Path("build"),
    params: ParamsOpt = Path("params.yaml"),
    steps: StepsOpt = None,
    cfg: CfgOpt = None,
    seed: SeedOpt = None,
    parts: Annotated[
        int, typer.Option("--parts", min=1, help="K parts of S, N vertices each (K > 1)")
    ] = 1,
    part_connect: Annotated[
        str, typer.Option("--part-connect", help="union (one T-Flow pass) or stitch")
    ] = "union",
) -> None:
    """A polygon mesh for a point cloud or mesh, with about N vertices (with --parts K, about
    N per part), in the condition's own frame."""
    from lato2.generate.files import generate_file
    from lato2.generate.pipeline import Generated
    from lato2.vflow.sample import sampler_of

    p = params_or_exit(params)

    def say(line: str) -> None:
        typer.echo(f"generate: {line}")

    def work() -> Generated:
        return generate_file(
            condition, out, num_vertices, models, p, sampler_of(p, steps, cfg, seed), say,
            parts, part_connect,
        )  # fmt: skip

    g = run_stage("generate", work, _errors())
    typer.echo(
        f"generate: {g.mesh.num_vertices} vertices, {g.mesh.num_faces} faces in "
        f"{sum(g.seconds.values()):.1f} s -> {out}"
    )


def eval_generate(
    store: StoreOpt,
    out: Annotated[
        Path, typer.Option("--out", help="scores JSON file (headline: metrics.json beside it)")
    ],
    split: Annotated[
        str | None,
        typer.Option("--split", help="train, val, test or all (default: generate.split)"),
    ] = None,
    params: ParamsOpt = Path("params.yaml"),
    models: ModelsOpt = Path("build"),
    scale: Annotated[
        float, typer.Option("--num-vertices-scale", min=0.01, help="N = s x the true count")
    ] = 1.0,
    meshes: Annotated[Path | None, typer.Option("--meshes", help="write each OBJ here")] = None,
    gallery: Annotated[
        Path | None, typer.Option("--gallery", help="write gallery.png here")
    ] = None,
    steps: StepsOpt = None,
    cfg: CfgOpt = None,
    seed: SeedOpt = None,
) -> None:
    """Generate each stored mesh from its own points and score it beside Screened Poisson."""
    from lato2.generate.stage import eval_generate as run
    from lato2.vflow.sample import sampler_of

    p = params_or_exit(params)
    sampler = sampler_of(p, steps, cfg, seed)
    m = run_stage(
        "eval-generate",
        lambda: run(store, out, p, models, split, scale, sampler, meshes, gallery),
        _errors(),
    )
    typer.echo(
        f"eval-generate: {m['num_meshes']} meshes, CD-L1 {m['cd_l1']:.4f} |NC| {m['nc']:.3f} "
        f"(Poisson {m['poisson_cd_l1']:.4f} / {m['poisson_nc']:.3f}), count error "
        f"{m['vertex_count_rel_err']:.3f} -> {out}"
    )


def evaluate(
    out: Annotated[
        Path, typer.Option("--out", help="tables JSON file (headline: metrics.json beside it)")
    ],
    store: StoreOpt = Path("build/samples"),
    models: ModelsOpt = Path("build"),
    generated: Annotated[
        Path, typer.Option("--generated", help="the generate stage's folder (scores.json)")
    ] = Path("build/generate"),
    params: ParamsOpt = Path("params.yaml"),
) -> None:
    """The paper's Tables 1, 2 and 5 and the vertex-count control at this scale, to OUT."""
    from lato2.generate.stage import evaluate_tables

    p = params_or_exit(params)

    def say(line: str) -> None:
        typer.echo(f"evaluate: {line}")

    run_stage("evaluate", lambda: evaluate_tables(store, models, generated, out, p, say), _errors())
    typer.echo(f"evaluate: tables -> {out}")


def register(app: typer.Typer) -> None:
    app.command("generate")(generate)
    app.command("eval-generate")(eval_generate)
    app.command("evaluate")(evaluate)
