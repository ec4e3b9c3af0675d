"""The mesh-folder manifest shared by `ingest` and `synth` (and read by `sample`).

A mesh folder is ``meshes/<id>.obj`` plus ``manifest.csv`` with one row per input.
Kept free of pymeshlab imports so that readers stay cheap.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from pathlib import Path

MANIFEST_COLUMNS = (
    "id",
    "source",
    "status",
    "num_vertices",
    "num_faces",
    "num_tri",
    "num_quad",
    "num_ngon",
    "num_components",
    "watertight",
    "split_polygons",
    "file_bytes",
)
MANIFEST = "manifest.csv"
SUMMARY = "summary.json"  # DVC metrics: a few headline counts, so `dvc metrics show` fits
REPORT = "report.json"  # everything else (reasons, totals, params): a plain output
MESHES = "meshes"


class ManifestError(ValueError):
    """A manifest whose columns are not MANIFEST_COLUMNS."""


def format_manifest(rows: Sequence[Mapping[str, object]]) -> str:
    """CSV text of ``rows`` in the order given (callers choose the sort)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=MANIFEST_COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def read_manifest(path: str | Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        if tuple(reader.fieldnames or ()) != MANIFEST_COLUMNS:
            raise ManifestError(f"{path}: unexpected columns {reader.fieldnames}")
        return list(reader)
