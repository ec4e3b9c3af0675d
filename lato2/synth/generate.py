"""The synth stage: ``count`` procedural meshes written in the same layout as ``ingest``.

``OUT/meshes/<id>.obj``, ``OUT/manifest.csv`` (``lato2.mesh.manifest.MANIFEST_COLUMNS``, so
``read_manifest`` accepts it), ``OUT/summary.json`` (DVC metrics, headline numbers),
``OUT/report.json`` (histograms, primitive and operation counts) and a wireframe
``OUT/preview.png``. Mesh i depends on (seed, i) only, so the output is
byte-identical for any worker count.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

from lato2.config.synth import SynthConfig
from lato2.mesh.manifest import format_manifest
from lato2.mesh.obj import format_obj, load_obj
from lato2.mesh.polymesh import PolyMesh
from lato2.synth.checks import problem
from lato2.synth.preview import preview_png
from lato2.synth.recipe import draw_mesh
from lato2.synth.summary import metrics as synth_metrics
from lato2.synth.summary import summarize
from lato2.utils.atomic import atomic_path, write_bytes, write_json, write_text
from lato2.utils.parallel import pmap
from lato2.utils.seeding import rng_for

MAX_ATTEMPTS = 20


class SynthError(RuntimeError):
    """A mesh index for which no clean mesh could be drawn (should not happen; a bug)."""


def mesh_id(index: int) -> str:
    return f"synth-{index:06d}"


def make_mesh(seed: int, index: int, cfg: SynthConfig | None = None) -> tuple[PolyMesh, str]:
    """Mesh ``index`` for ``seed``: all draws from ``rng_for(seed, "synth", index)``.

    A draw that fails the checks (near-coincident parts, a sliver) is redrawn from the same
    stream, so the result is still a pure function of (seed, index, cfg).
    """
    cfg = cfg or SynthConfig()
    rng = rng_for(seed, "synth", index)
    why = "no attempt"
    for _ in range(MAX_ATTEMPTS):
        mesh, recipe = draw_mesh(rng, cfg)
        why = problem(mesh) or ("too many vertices" if mesh.num_vertices > cfg.max_vertices else "")
        if not why:
            return mesh, recipe
    raise SynthError(f"{mesh_id(index)}: no clean mesh in {MAX_ATTEMPTS} draws (last: {why})")


def manifest_row(mid: str, source: str, mesh: PolyMesh, file_bytes: int) -> dict[str, object]:
    """Ingest's columns; nothing is split by cleanup, and file_bytes is the written OBJ."""
    return {
        "id": mid,
        "source": source,
        "status": "ok",
        "num_vertices": mesh.num_vertices,
        "num_faces": mesh.num_faces,
        **mesh.counts(),
        "num_components": mesh.num_components(),
        "watertight": mesh.is_watertight(),
        "split_polygons": 0,
        "file_bytes": file_bytes,
    }


def _write_one(index: int, seed: int, cfg: SynthConfig, mesh_dir: Path) -> dict[str, object]:
    mid = mesh_id(index)
    mesh, recipe = make_mesh(seed, index, cfg)
    data = format_obj(mesh).encode("utf-8")
    write_bytes(mesh_dir / f"{mid}.obj", data)
    return manifest_row(mid, recipe, mesh, len(data))


def synth_folder(out: str | Path, cfg: SynthConfig, seed: int) -> dict[str, object]:
    """Generate ``cfg.count`` meshes into ``out``; returns the report written to report.json
    (summary.json holds its headline numbers).

    The meshes folder is built aside and swapped in whole, so a rerun with a smaller count
    leaves no stale meshes and a killed run leaves the previous output intact.
    """
    out = Path(out)
    with atomic_path(out / "meshes") as mesh_dir:
        mesh_dir.mkdir(parents=True)
        job = partial(_write_one, seed=seed, cfg=cfg, mesh_dir=mesh_dir)
        rows = pmap(job, list(range(cfg.count)), cfg.workers, desc="synth")
    write_text(out / "manifest.csv", format_manifest(rows))
    summary = summarize(rows, seed=seed, cfg=cfg)
    write_json(out / "report.json", summary)
    write_json(out / "summary.json", synth_metrics(summary))
    shown = rows[: cfg.preview_count]
    meshes = [load_obj(out / "meshes" / f"{r['id']}.obj") for r in shown]
    titles = [f"{r['id']} V={r['num_vertices']}\n{r['source']}" for r in shown]
    write_bytes(out / "preview.png", preview_png(meshes, titles))
    return summary
