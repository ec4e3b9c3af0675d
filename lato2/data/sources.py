"""The meshes to sample: ``status == ok`` rows of one or more ingest/synth output folders.

Each folder holds ``manifest.csv`` (columns id, status, ...) and ``meshes/<id>.obj``. Meshes
are ordered by id across all folders, so the store layout does not depend on folder order.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class SourceMesh:
    id: str
    path: Path  # the polygon OBJ
    folder: str  # the --src folder, as given (posix)
    source: str  # the manifest's ``source`` column ("" when absent)


def _read_folder(folder: Path) -> list[SourceMesh]:
    manifest = folder / "manifest.csv"
    if not manifest.is_file():
        raise FileNotFoundError(f"no manifest.csv in sample source folder {folder}")
    with manifest.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        missing = {"id", "status"} - set(reader.fieldnames or ())
        if missing:
            raise ValueError(f"{manifest}: missing column(s) {sorted(missing)}")
        rows = [r for r in reader if r["status"] == "ok"]
    out = []
    for r in rows:
        path = folder / "meshes" / f"{r['id']}.obj"
        if not r["id"] or "/" in r["id"] or not path.is_file():
            raise FileNotFoundError(f"{manifest}: row {r['id']!r} is ok but {path} is missing")
        out.append(SourceMesh(r["id"], path, folder.as_posix(), r.get("source") or ""))
    return out


def list_sources(folders: Sequence[str | Path]) -> list[SourceMesh]:
    """All ok meshes of ``folders`` sorted by id; a duplicate id is an error naming both."""
    if not folders:
        raise ValueError("no sample source folders given")
    seen: dict[str, SourceMesh] = {}
    for folder in folders:
        for m in _read_folder(Path(folder)):
            if m.id in seen:
                raise ValueError(
                    f"duplicate mesh id {m.id!r} in {seen[m.id].folder} and {m.folder}"
                )
            seen[m.id] = m
    return [seen[k] for k in sorted(seen)]
