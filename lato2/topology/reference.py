"""Ground-truth polygon meshes for scoring face recovery.

OBJ keeps its authored polygons (``lato2.mesh.load_mesh``). GLB/glTF are triangle-only and
split vertices at attribute seams, so they are welded by exact position first
(``PolyMesh.welded``): otherwise the edges of one triangle would not touch its neighbours and
no cycle could close across a seam.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lato2.mesh.io import TRIANGLE_FORMATS, load_mesh
from lato2.mesh.polymesh import PolyMesh
from lato2.metrics.sets import canonical_polygon

MESH_SUFFIXES = (".obj", ".glb", ".gltf")


def load_reference(path: str | Path) -> PolyMesh:
    """The mesh at ``path`` with position-welded vertices (GLB/glTF) and its polygons."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise ValueError(f"unsupported mesh file {path} (expected one of {MESH_SUFFIXES})")
    mesh = load_mesh(path)
    return mesh.welded() if suffix in TRIANGLE_FORMATS else mesh


def reference_polygons(mesh: PolyMesh) -> list[list[int]]:
    """Ground-truth faces to score against: consecutive repeats collapsed, polygons with < 3
    distinct corners or a repeated corner dropped, duplicates (either winding) removed."""
    out: dict[tuple[int, ...], list[int]] = {}
    for p in mesh.polygons():
        q = p[np.r_[True, p[1:] != p[:-1]]]
        if len(q) > 1 and q[0] == q[-1]:
            q = q[:-1]
        if len(q) < 3 or len(np.unique(q)) < len(q):
            continue
        out.setdefault(canonical_polygon(q), q.tolist())
    return list(out.values())


def mesh_files(*folders: str | Path) -> list[Path]:
    """Mesh files (OBJ, GLB, glTF) under the folders that exist, sorted; side files skipped."""
    found: list[Path] = []
    for folder in folders:
        root = Path(folder)
        if root.is_dir():
            found += [p for p in root.rglob("*") if p.suffix.lower() in MESH_SUFFIXES]
    return sorted(found)
