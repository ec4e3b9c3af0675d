"""`lato2 synth`: procedural meshes in the ingest layout (logic in lato2.synth.generate)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.common import ParamsOpt, params_or_exit

OutOpt = Annotated[Path, typer.Option("--out", help="output folder (meshes/, manifest.csv, ...)")]


def synth(out: OutOpt = Path("build/synth"), params: ParamsOpt = Path("params.yaml")) -> None:
    """Generate synth.count procedural meshes seeded by the top-level seed."""
    from lato2.synth.generate import synth_folder  # lazy: the CLI starts fast

    p = params_or_exit(params)
    summary = synth_folder(out, p.synth, p.seed)
    typer.echo(
        f"synth: {summary['num_meshes']} meshes in {out} "
        f"(quad-dominant {summary['fraction_quad_dominant']:.0%}, "
        f"all-triangle {summary['fraction_all_triangles']:.0%})"
    )


def register(app: typer.Typer) -> None:
    app.command("synth")(synth)
