"""pymeshlab cleanup that keeps the authored polygons.

pymeshlab works on triangles. Each polygon is fan-triangulated and its index travels through
every filter as a face attribute ``poly_id``; afterwards the surviving triangles of each
polygon are regrouped and the polygon is rebuilt as the boundary cycle of its group (interior
diagonals appear once in each direction and cancel). So a quad contributes its 4 edges, never
its diagonal. Where a filter broke a polygon so that its group is no longer a disk bounded by
one cycle, the group becomes one polygon per cycle, or its triangles.

Two decisions are taken per polygon rather than per triangle, because a triangle-level
filter would corrupt authored polygons:
- duplicates: two polygons with the same corner cycle (either winding) are duplicates; the
  first is kept. Triangle-level removal could keep half of each copy.
- degenerate: a polygon is dropped only when *all* its fan triangles are null. An n-gon with
  three collinear corners has a zero-area fan triangle but is a valid authored face.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pymeshlab

from lato2.config.ingest import IngestConfig
from lato2.mesh.polymesh import PolyMesh

POLY_ATTR = "poly_id"


class CleanupError(RuntimeError):
    """pymeshlab lost the polygon attribute or failed: the result could not be trusted."""


@dataclass(frozen=True)
class CleanResult:
    mesh: PolyMesh
    split_polygons: int  # authored polygons that had to be split into several faces


# ------------------------------------------------------------------------ pymeshlab round trip
def _run_filters(mesh: PolyMesh, filters: list[tuple[str, dict]]) -> tuple[np.ndarray, ...]:
    """Run filters on the fan triangulation; (vertices, triangles, poly id per triangle)."""
    tris, pid = mesh.triangulate()
    m = pymeshlab.Mesh(vertex_matrix=mesh.vertices, face_matrix=tris.astype(np.int32))
    m.add_face_custom_scalar_attribute(pid.astype(np.float64), POLY_ATTR)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(m)
    for name, kwargs in filters:
        if ms.current_mesh().face_number() == 0:
            break
        try:
            getattr(ms, name)(**kwargs)
        except pymeshlab.PyMeshLabException as exc:
            raise CleanupError(f"{name}: {exc}") from exc
    out = ms.current_mesh()
    try:
        new_pid = out.face_custom_scalar_attribute_array(POLY_ATTR)
    except Exception as exc:
        raise CleanupError(f"face attribute {POLY_ATTR!r} did not survive the filters") from exc
    faces = out.face_matrix().astype(np.int64)
    if len(new_pid) != len(faces):
        raise CleanupError(f"face attribute {POLY_ATTR!r} has the wrong length")
    return out.vertex_matrix().astype(np.float64), faces, np.rint(new_pid).astype(np.int64)


def _group_cycles(tris: list[tuple[int, int, int]]) -> list[list[int]] | None:
    """Boundary cycles of one polygon's triangles, or None if they do not form disks.

    A fan-triangulated disk with k boundary corners has exactly k - 2 triangles; checking
    that against the cycles rejects annuli, folded or partly cancelled groups.
    """
    tris = [t for t in tris if len(set(t)) == 3]
    if len(tris) <= 1:
        return [list(t) for t in tris]
    count: Counter[tuple[int, int]] = Counter()
    for a, b, c in tris:
        count.update(((a, b), (b, c), (c, a)))
    nxt: dict[int, int] = {}
    for (a, b), n in count.items():  # insertion order: the cycle starts at the fan apex
        net = n - count.get((b, a), 0)
        if net > 1 or (net == 1 and a in nxt):
            return None
        if net == 1:
            nxt[a] = b
    if len(set(nxt.values())) != len(nxt):
        return None
    cycles: list[list[int]] = []
    seen: set[int] = set()
    for start in nxt:
        if start in seen:
            continue
        cyc, v = [start], nxt[start]
        seen.add(start)
        while v != start:
            if v not in nxt or v in seen:
                return None
            cyc.append(v)
            seen.add(v)
            v = nxt[v]
        cycles.append(cyc)
    if sum(len(c) - 2 for c in cycles) != len(tris):
        return None
    return cycles


def regroup(vertices: np.ndarray, tris: np.ndarray, pid: np.ndarray) -> tuple[PolyMesh, int]:
    """Rebuild polygons from triangles tagged with their polygon id; (mesh, split count)."""
    order = np.argsort(pid, kind="stable")
    tris, pid = tris[order], pid[order]
    bounds = np.flatnonzero(np.diff(pid)) + 1
    polys: list[list[int]] = []
    split = 0
    for group in np.split(tris, bounds) if len(tris) else []:
        if len(group) == 1:
            if len(set(group[0].tolist())) == 3:
                polys.append(group[0].tolist())
            continue
        as_tuples = [tuple(t) for t in group.tolist()]
        cycles = _group_cycles(as_tuples)
        if cycles is None:
            cycles = [list(t) for t in as_tuples if len(set(t)) == 3]
        split += len(cycles) > 1
        polys.extend(cycles)
    return PolyMesh.from_polygons(vertices, polys), split


def _filtered(mesh: PolyMesh, filters: list[tuple[str, dict]]) -> tuple[PolyMesh, int]:
    """Apply filters; skip the regroup when nothing changed (the common case)."""
    if not filters or mesh.num_faces == 0:
        return mesh, 0
    v, tris, pid = _run_filters(mesh, filters)
    old_tris, old_pid = mesh.triangulate()
    if (
        v.shape == mesh.vertices.shape
        and np.array_equal(v, mesh.vertices)
        and np.array_equal(tris, old_tris)
        and np.array_equal(pid, old_pid)
    ):
        return mesh, 0
    return regroup(v, tris, pid)


# ------------------------------------------------------------------------ polygon-level steps
def _cycle_key(poly: np.ndarray) -> tuple[int, ...]:
    """Same key for a corner cycle under rotation and reversal."""
    p = poly.tolist()
    i = p.index(min(p))
    fwd = p[i:] + p[:i]
    rev = [fwd[0]] + fwd[1:][::-1]
    return tuple(min(fwd, rev))


def drop_duplicate_polygons(mesh: PolyMesh) -> PolyMesh:
    seen: set[tuple[int, ...]] = set()
    keep = []
    for p in mesh.polygons():
        key = _cycle_key(p)
        if key not in seen:
            seen.add(key)
            keep.append(p)
    return mesh if len(keep) == mesh.num_faces else PolyMesh.from_polygons(mesh.vertices, keep)


def drop_null_polygons(mesh: PolyMesh) -> PolyMesh:
    """Drop polygons whose every fan triangle pymeshlab calls null (zero area)."""
    if mesh.num_faces == 0:
        return mesh
    v, _, pid = _run_filters(mesh, [("meshing_remove_null_faces", {})])
    if len(v) != mesh.num_vertices:
        raise CleanupError("meshing_remove_null_faces changed the vertex set")
    alive = np.zeros(mesh.num_faces, bool)
    alive[pid] = True
    if alive.all():
        return mesh
    polys = [p for p, a in zip(mesh.polygons(), alive, strict=True) if a]
    return PolyMesh.from_polygons(mesh.vertices, polys)


# ------------------------------------------------------------------------------- the pipeline
Step = Callable[[PolyMesh], tuple[PolyMesh, int]]


def _steps(cfg: IngestConfig, diag: float) -> list[Step]:
    """The enabled steps. Thresholds are absolute (fraction x bbox diagonal): pymeshlab's
    PercentageValue did not match that reading for small values in our tests."""

    def pml(*filters: tuple[str, dict]) -> Step:
        return lambda m: _filtered(m, list(filters))

    def poly(fn: Callable[[PolyMesh], PolyMesh]) -> Step:
        return lambda m: (fn(m), 0)

    steps: list[Step] = []
    if cfg.merge_close_vertices:
        thr = pymeshlab.PureValue(cfg.merge_threshold * diag)
        steps.append(pml(("meshing_merge_close_vertices", {"threshold": thr})))
    if cfg.remove_duplicates:
        steps.append(pml(("meshing_remove_duplicate_vertices", {})))
        steps.append(poly(drop_duplicate_polygons))
        steps.append(pml(("meshing_remove_duplicate_faces", {})))
    if cfg.remove_degenerate:
        steps.append(poly(drop_null_polygons))
    if cfg.repair_non_manifold:
        steps.append(
            pml(
                ("meshing_repair_non_manifold_edges", {"method": "Remove Faces"}),
                ("meshing_repair_non_manifold_vertices", {"vertdispratio": 0.0}),
            )
        )
    if cfg.drop_small_components:
        thr = pymeshlab.PureValue(cfg.min_component_fraction * diag)
        steps.append(
            pml(
                (
                    "meshing_remove_connected_component_by_diameter",
                    {"mincomponentdiag": thr, "removeunref": True},
                )
            )
        )
    if cfg.remove_unreferenced:
        steps.append(pml(("meshing_remove_unreferenced_vertices", {})))
    return steps


def clean_mesh(mesh: PolyMesh, cfg: IngestConfig) -> CleanResult:
    """Run the enabled cleanup steps in a fixed order; polygons are kept where possible."""
    v = mesh.vertices
    if not np.isfinite(v).all():
        raise CleanupError("non-finite vertex coordinates")
    split = 0
    diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0))) if len(v) else 0.0
    for step in _steps(cfg, diag):
        mesh, n = step(mesh)
        split += n
    if cfg.remove_unreferenced and mesh.num_faces == 0:  # every vertex is unreferenced
        mesh = PolyMesh.from_polygons(np.zeros((0, 3)), [])
    return CleanResult(mesh, split)
