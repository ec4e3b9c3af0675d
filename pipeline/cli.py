"""The ``lato2`` command: one sub-command per pipeline stage (see dvc.yaml)."""

from __future__ import annotations

import typer

app = typer.Typer(
    name="lato2",
    help="LATO.2 pipeline stages. Each is a thin layer over the importable lato2 package.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _register() -> None:
    # Each stage module exposes `register(app)`; listed in DAG order.
    from pipeline import (
        edit,
        generate,
        ingest,
        latents,
        params,
        sample,
        synth,
        tflow,
        tvae,
        vflow,
        vvae,
    )

    for mod in (params, ingest, synth, sample, vvae, tvae, latents, vflow, tflow, generate, edit):
        mod.register(app)


_register()

if __name__ == "__main__":  # pragma: no cover
    app()
