"""The ingest stage: a folder of real meshes -> cleaned, normalised polygon OBJs + manifest.

Layout of OUT:
- ``meshes/<id>.obj``: cleaned (lato2.mesh.clean), normalised into [-0.5, 0.5]^3.
- ``manifest.csv``: one row per input file, sorted by source; ``status`` is ``ok`` or a
  short rejection reason. Sharded runs write ``manifest.shard-IIIII-of-NNNNN.csv`` instead,
  and :func:`merge_shards` joins them.
- ``summary.json``: the DVC metrics, a few headline counts (:data:`METRIC_KEYS`); and
  ``report.json``: the full deterministic report (rejection reasons, polygon totals,
  params). No timings in either, so both diff cleanly.

Each mesh is processed in its own forked process: a segfault or hang inside pymeshlab or
trimesh becomes a ``worker_crash`` / ``timeout`` row instead of killing the stage.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lato2.config.ingest import IngestConfig
from lato2.mesh.clean import CleanupError, clean_mesh
from lato2.mesh.io import load_mesh
from lato2.mesh.manifest import (
    MANIFEST,
    MANIFEST_COLUMNS,
    MESHES,
    REPORT,
    SUMMARY,
    read_manifest,
)
from lato2.mesh.manifest import format_manifest as _format_rows
from lato2.mesh.normalize import DegenerateMeshError, normalize
from lato2.mesh.obj import MeshFormatError, save_obj
from lato2.mesh.polymesh import PolyMesh
from lato2.utils.atomic import write_json, write_text
from lato2.utils.isolated import isolated_map
from lato2.utils.seeding import stable_hash

_MAX_ID = 160
_MAX_STATUS = 160

Row = dict[str, str]
# summary.json (DVC metrics): headline counts only; the rest goes to report.json
METRIC_KEYS: tuple[str, ...] = (
    "num_inputs",
    "num_ok",
    "num_rejected",
    "total_faces",
    "total_quads",
)


class IngestError(RuntimeError):
    """The stage as a whole failed (bad folder, too many rejections, missing shards)."""


# ------------------------------------------------------------------------------ inputs and ids
def discover(src: Path, extensions: Sequence[str]) -> list[str]:
    """Input files under ``src`` (recursive), as sorted posix paths relative to ``src``.

    Companion files (.mtl, .bin, textures) are not inputs; hidden folders are skipped.
    """
    if not src.is_dir():
        raise IngestError(f"source folder not found: {src}")
    exts = {e.lower() for e in extensions}
    found = []
    for p in src.rglob("*"):
        rel = p.relative_to(src)
        if (
            p.is_file()
            and p.suffix.lower() in exts
            and not any(part.startswith(".") for part in rel.parts[:-1])
        ):
            found.append(rel.as_posix())
    return sorted(found)


def _sanitize(stem: str) -> str:
    s = re.sub(r"[^A-Za-z0-9._-]", "_", stem.replace("/", "__"))
    s = "_" + s[1:] if s.startswith(".") else s
    if len(s) > _MAX_ID:
        s = f"{s[: _MAX_ID - 17]}__{stable_hash(stem):016x}"[:_MAX_ID]
    return s or "_"


def make_ids(sources: Sequence[str]) -> list[str]:
    """Stable, unique, file-name-safe ids from relative paths (``a/b.obj`` -> ``a__b``).

    Paths that collide (``a.obj`` and ``a.ply``, or names equal up to case or sanitising)
    get the extension, then a hash of the source, appended. Computed over the whole input
    list, before sharding, so an id never depends on the shard.
    """

    def collisions(ids: list[str]) -> set[str]:
        c = Counter(i.lower() for i in ids)
        return {i for i in ids if c[i.lower()] > 1}

    ids = [_sanitize(s.rsplit(".", 1)[0] if "." in Path(s).name else s) for s in sources]
    dup = collisions(ids)
    ids = [
        f"{i}__{Path(s).suffix.lstrip('.').lower()}" if i in dup else i
        for i, s in zip(ids, sources, strict=True)
    ]
    dup = collisions(ids)
    ids = [
        f"{i}__{stable_hash(s) & 0xFFFFFFFF:08x}" if i in dup else i
        for i, s in zip(ids, sources, strict=True)
    ]
    if collisions(ids):  # pragma: no cover - would need a 32-bit hash collision
        raise IngestError("could not derive unique mesh ids")
    return ids


# ------------------------------------------------------------------------------ one mesh
@dataclass(frozen=True)
class Job:
    src_root: Path
    source: str
    mesh_id: str
    mesh_dir: Path
    cfg: IngestConfig


def _describe(mesh: PolyMesh, topology: bool) -> dict[str, str]:
    row = {"num_vertices": str(mesh.num_vertices), "num_faces": str(mesh.num_faces)}
    row.update({k: str(v) for k, v in mesh.counts().items()})
    if topology:
        row["num_components"] = str(mesh.num_components())
        row["watertight"] = str(mesh.is_watertight())
    return row


def _one_line(msg: str, job: Job) -> str:
    msg = msg.replace(str(job.src_root), "<src>")
    msg = " ".join(msg.split())
    return msg if len(msg) <= _MAX_STATUS else msg[: _MAX_STATUS - 3] + "..."


def _rejection(mesh: PolyMesh) -> str:
    """Reasons to reject a freshly loaded mesh before cleanup ("" if none)."""
    if not np.isfinite(mesh.vertices).all():
        return "non_finite"
    if mesh.num_faces == 0:
        return "empty"
    return ""


def _process(job: Job, row: Row) -> None:
    """Fill ``row`` for one input; raise only on bugs (caught by :func:`process_one`)."""
    cfg = job.cfg
    path = job.src_root / job.source
    size = path.stat().st_size
    row["file_bytes"] = str(size)
    if size > cfg.max_file_mb * 2**20:
        row["status"] = "file_too_large"
        return
    try:
        mesh = load_mesh(path)
    except (MeshFormatError, OSError, UnicodeError) as exc:
        row["status"] = _one_line(f"load_error: {exc}", job)
        return
    row.update(_describe(mesh, topology=False))
    if why := _rejection(mesh):
        row["status"] = why
        return
    try:
        result = clean_mesh(mesh, cfg)
    except CleanupError as exc:
        row["status"] = _one_line(f"cleanup_error: {exc}", job)
        return
    mesh = result.mesh
    row.update(_describe(mesh, topology=True))
    row["split_polygons"] = str(result.split_polygons)
    if mesh.num_faces == 0:
        row["status"] = "empty_after_cleanup"
    elif mesh.num_vertices < cfg.min_vertices:
        row["status"] = "too_few_vertices"
    elif mesh.num_vertices > cfg.max_vertices:
        row["status"] = "too_many_vertices"
    else:
        try:
            mesh = normalize(mesh)
        except DegenerateMeshError as exc:
            row["status"] = _one_line(f"degenerate: {exc}", job)
            return
        save_obj(job.mesh_dir / f"{job.mesh_id}.obj", mesh)
        row["status"] = "ok"


def _blank_row(job: Job) -> Row:
    """Every manifest column present (empty), with the job's id and source filled in."""
    row: Row = dict.fromkeys(MANIFEST_COLUMNS, "")
    row.update(id=job.mesh_id, source=job.source)
    return row


def process_one(job: Job) -> Row:
    """The manifest row for one input. Never raises: any failure becomes the status."""
    row = _blank_row(job)
    try:
        _process(job, row)
    except Exception as exc:  # a bug or an unforeseen library error: record, keep going
        row["status"] = _one_line(f"error: {type(exc).__name__}: {exc}", job)
    return row


# ------------------------------------------------------------------------------ isolation
def _crash_row(job: Job, status: str) -> Row:
    return {**_blank_row(job), "status": status}


def run_isolated(
    fn: Callable[[Job], Row], jobs: Sequence[Job], workers: int, timeout_s: float
) -> list[Row]:
    """``fn`` on each job in its own forked process (``lato2.utils.isolated.isolated_map``):
    a crash or a hang becomes a ``worker_crash`` / ``timeout`` row; rows in job order."""
    return isolated_map(fn, jobs, workers, timeout_s, _crash_row, desc="ingest", unit="mesh")


# ------------------------------------------------------------------------------ manifest
def format_manifest(rows: Sequence[Row]) -> str:
    return _format_rows(sorted(rows, key=lambda r: r["source"]))


def shard_manifest_name(index: int, count: int) -> str:
    return f"manifest.shard-{index:05d}-of-{count:05d}.csv"


def summarize(rows: Sequence[Row], cfg: IngestConfig) -> dict:
    """The deterministic report (report.json): counts only, no timings. It also holds every
    key of :func:`metrics`."""
    ok = [r for r in rows if r["status"] == "ok"]
    reasons = Counter(r["status"].split(":", 1)[0] for r in rows if r["status"] != "ok")
    totals = {
        k: sum(int(r[k]) for r in ok)
        for k in ("num_vertices", "num_faces", "num_tri", "num_quad", "num_ngon", "split_polygons")
    }
    totals["watertight"] = sum(r["watertight"] == "True" for r in ok)
    n = len(rows)
    return {
        "num_inputs": n,
        "num_ok": len(ok),
        "num_rejected": n - len(ok),
        "reject_fraction": round((n - len(ok)) / n, 6) if n else 0.0,
        "rejected": dict(sorted(reasons.items())),
        "totals": totals,
        "params": cfg.model_dump(mode="json", exclude={"workers"}),  # not the output's
        "total_faces": totals["num_faces"],
        "total_quads": totals["num_quad"],
    }


def metrics(report: dict) -> dict:
    """summary.json, the stage's DVC metrics: the headline counts of ``report``."""
    return {k: report[k] for k in METRIC_KEYS}


def _finalize(out: Path, rows: list[Row], cfg: IngestConfig) -> dict:
    """Write manifest.csv, summary.json and report.json, drop stale meshes, then enforce the
    reject limit. Returns the report."""
    sources = [r["source"] for r in rows]
    if len(set(sources)) != len(sources):
        raise IngestError("the same source appears in more than one manifest row")
    write_text(out / MANIFEST, format_manifest(rows))
    summary = summarize(rows, cfg)
    write_json(out / REPORT, summary)
    write_json(out / SUMMARY, metrics(summary))
    keep = {f"{r['id']}.obj" for r in rows if r["status"] == "ok"}
    mesh_dir = out / MESHES
    mesh_dir.mkdir(parents=True, exist_ok=True)
    for p in mesh_dir.iterdir():
        if p.name not in keep and p.is_file():
            p.unlink()
    if summary["reject_fraction"] > cfg.max_reject_fraction:
        raise IngestError(
            f"{summary['num_rejected']} of {summary['num_inputs']} inputs rejected "
            f"({summary['reject_fraction']:.1%}), above ingest.max_reject_fraction="
            f"{cfg.max_reject_fraction}; reasons {summary['rejected']}; see {out / MANIFEST}"
        )
    return summary


# ------------------------------------------------------------------------------ entry points
def _warm_imports() -> None:
    """Import the lazily loaded libraries once in the parent, so forked workers inherit them
    instead of each paying the import (trimesh alone takes about a second)."""
    import scipy.sparse.csgraph  # noqa: F401
    import trimesh  # noqa: F401


def ingest_folder(
    src: str | Path,
    out: str | Path,
    cfg: IngestConfig,
    shard_index: int = 0,
    shard_count: int = 1,
) -> dict:
    """Ingest every mesh under ``src`` (or shard ``shard_index`` of ``shard_count``).

    Returns the report (:func:`summarize`). Unsharded, it also writes manifest.csv,
    summary.json and report.json; sharded, it writes this shard's manifest only and
    :func:`merge_shards` finishes the job.
    """
    src, out = Path(src), Path(out)
    if shard_count < 1 or not 0 <= shard_index < shard_count:
        raise IngestError(f"shard index {shard_index} is not in [0, {shard_count})")
    sources = discover(src, cfg.extensions)
    if not sources:
        raise IngestError(f"no files with extensions {list(cfg.extensions)} under {src}")
    ids = make_ids(sources)
    mesh_dir = out / MESHES
    mesh_dir.mkdir(parents=True, exist_ok=True)
    jobs = [
        Job(src, s, i, mesh_dir, cfg)
        for s, i in list(zip(sources, ids, strict=True))[shard_index::shard_count]
    ]
    _warm_imports()
    rows = run_isolated(process_one, jobs, cfg.workers, cfg.mesh_timeout_s)
    if shard_count == 1:
        return _finalize(out, rows, cfg)
    write_text(out / shard_manifest_name(shard_index, shard_count), format_manifest(rows))
    return summarize(rows, cfg)


def merge_shards(out: str | Path, cfg: IngestConfig) -> dict:
    """Join ``manifest.shard-*-of-N.csv`` into manifest.csv + summary.json + report.json."""
    out = Path(out)
    found: dict[int, set[int]] = {}
    for p in out.glob("manifest.shard-*-of-*.csv"):
        m = re.fullmatch(r"manifest\.shard-(\d{5})-of-(\d{5})\.csv", p.name)
        if m:
            found.setdefault(int(m.group(2)), set()).add(int(m.group(1)))
    if len(found) != 1:
        raise IngestError(
            f"expected shard manifests of one shard count in {out}, found counts {sorted(found)}"
        )
    [(count, have)] = found.items()
    missing = sorted(set(range(count)) - have)
    if missing:
        raise IngestError(f"missing shard manifests {missing} of {count} in {out}")
    rows = [r for i in range(count) for r in read_manifest(out / shard_manifest_name(i, count))]
    return _finalize(out, rows, cfg)
