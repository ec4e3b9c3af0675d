"""`lato2 stitch` and `lato2 transform-part` (logic in lato2.edit.stage)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.common import ParamsOpt, params_or_exit, run_stage
from pipeline.tflow import SeedOpt, StepsOpt, TVAEOpt, _errors

OutOpt = Annotated[Path, typer.Option("--out", help="mesh file: OBJ (polygons), PLY or GLB")]
TFlowOpt = Annotated[Path, typer.Option("--tflow", help="T-Flow model directory")]


def _echo(stage: str, r: dict, out: Path) -> None:
    typer.echo(f"{stage}: " + ", ".join(f"{k} {v:.4g}" for k, v in r.items()) + f" -> {out}")


def stitch(
    meshes: Annotated[list[Path], typer.Argument(help="two or more mesh files")],
    out: OutOpt,
    align: Annotated[
        str,
        typer.Option(
            "--align",
            help="auto (in place when the inputs touch or their rims face each other, else "
            "bbox), bbox (side by side) or none (in place)",
        ),
    ] = "auto",
    keep_internal: Annotated[
        bool, typer.Option("--keep-internal", help="keep every input face; add bridges only")
    ] = False,
    tflow: TFlowOpt = Path("build/tflow"),
    tvae: TVAEOpt = Path("build/tvae"),
    params: ParamsOpt = Path("params.yaml"),
    steps: StepsOpt = None,
    seed: SeedOpt = None,
) -> None:
    """Stitch meshes: the T-Flow re-connects the junction; faces away from it are kept and
    the new ones are marked (OBJ group ``new``, red in PLY/GLB)."""
    from lato2.edit.stage import stitch_files

    p = params_or_exit(params)
    r = run_stage(
        "stitch",
        lambda: stitch_files(meshes, out, tflow, tvae, p, align, keep_internal, steps, seed),
        _errors(),
    )
    _echo("stitch", r, out)


def transform_part(
    mesh: Annotated[Path, typer.Option("--mesh", help="input mesh")],
    select: Annotated[
        str, typer.Option("--select", help="box:X0,Y0,Z0,X1,Y1,Z1 | sphere:CX,CY,CZ,R | ids:FILE")
    ],
    out: OutOpt,
    rotate: Annotated[
        str | None, typer.Option("--rotate", help="AXIS,DEG about the part's centroid")
    ] = None,
    translate: Annotated[str | None, typer.Option("--translate", help="X,Y,Z")] = None,
    tflow: TFlowOpt = Path("build/tflow"),
    tvae: TVAEOpt = Path("build/tvae"),
    params: ParamsOpt = Path("params.yaml"),
    steps: StepsOpt = None,
    seed: SeedOpt = None,
) -> None:
    """Move a selected part; only the faces joining moved and fixed vertices are regenerated.
    Prints the naive result's stretched and self-intersecting faces next to ours."""
    from lato2.edit.stage import transform_file

    p = params_or_exit(params)
    r = run_stage(
        "transform-part",
        lambda: transform_file(mesh, select, out, tflow, tvae, p, rotate, translate, steps, seed),
        _errors(),
    )
    _echo("transform-part", r, out)


def register(app: typer.Typer) -> None:
    app.command("stitch")(stitch)
    app.command("transform-part")(transform_part)
