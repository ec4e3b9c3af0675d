"""`lato2 params ...`: validate params files and lay a profile over them."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from lato2.config import ParamsError
from lato2.config.profile import apply_profile, dump_yaml
from lato2.utils.atomic import write_text
from pipeline.common import ParamsOpt, params_or_exit

params_app = typer.Typer(help="Validate params.yaml; apply a profile (e.g. profiles/paper.yaml).")


@params_app.command("check")
def check(params: ParamsOpt = Path("params.yaml")) -> None:
    """Validate a params file; exit 2 with the dotted key and reason on a bad value."""
    params_or_exit(params)
    typer.echo(f"{params}: ok")


@params_app.command("apply-profile")
def apply(
    profile: Annotated[Path, typer.Argument(help="partial params file, e.g. profiles/paper.yaml")],
    params: ParamsOpt = Path("params.yaml"),
    out: Annotated[Path | None, typer.Option(help="write here instead of over --params")] = None,
) -> None:
    """Merge PROFILE over --params and write the result (validated first)."""
    try:
        merged, _ = apply_profile(params, profile)
    except ParamsError as exc:
        typer.secho(str(exc), err=True, fg=typer.colors.RED)
        raise typer.Exit(2) from None
    write_text(out or params, dump_yaml(merged))
    typer.echo(f"wrote {out or params} ({params} + {profile})")


def register(app: typer.Typer) -> None:
    app.add_typer(params_app, name="params")
