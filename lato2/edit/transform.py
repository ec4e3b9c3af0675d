"""Part transformation: move a selected part, keep both parts' faces, re-join them."""

from __future__ import annotations

import numpy as np

from lato2.config import Params
from lato2.edit.merge import Edit, regenerate
from lato2.edit.region import face_corners, polygons_of, transition_faces
from lato2.mesh.polymesh import PolyMesh
from lato2.tflow.connect import TopologyModels


def rotation_matrix(axis: int, degrees: float) -> np.ndarray:
    """``[3,3]`` right-handed rotation by ``degrees`` about the coordinate ``axis``."""
    a = np.deg2rad(degrees)
    c, s = np.cos(a), np.sin(a)
    i, j = [k for k in range(3) if k != axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


def moved_vertices(
    vertices: np.ndarray,
    selected: np.ndarray,
    rotate: tuple[int, float] | None = None,
    translate: np.ndarray | None = None,
) -> np.ndarray:
    """The vertices with the ``selected`` ones rotated about their centroid or translated."""
    v = np.asarray(vertices, np.float64).copy()
    sel = np.asarray(selected, bool)
    if rotate is not None and rotate[1] % 360 != 0:  # (v - c) + c need not round back to v
        centre = v[sel].mean(axis=0)
        v[sel] = (v[sel] - centre) @ rotation_matrix(*rotate).T + centre
    if translate is not None and np.any(translate):
        v[sel] += np.asarray(translate, np.float64)
    return v


def naive(mesh: PolyMesh, selected: np.ndarray, **move: object) -> PolyMesh:
    """The moved vertices with the old connectivity (the baseline the issue reports)."""
    return mesh.with_vertices(moved_vertices(mesh.vertices, selected, **move))  # type: ignore[arg-type]


def transform_part(
    mesh: PolyMesh,
    selected: np.ndarray,
    models: TopologyModels,
    params: Params,
    rotate: tuple[int, float] | None = None,
    translate: np.ndarray | None = None,
    steps: int | None = None,
    seed: int | None = None,
) -> Edit:
    """Move the ``selected`` part; every face but the transition faces
    (`region.transition_faces`) is kept verbatim, the transition is regenerated. A move
    that changes no vertex returns the input unchanged (no flow run)."""
    v = moved_vertices(mesh.vertices, selected, rotate, translate)
    if np.array_equal(v, mesh.vertices):
        none = np.zeros(mesh.num_faces, bool)
        return Edit(mesh, none, np.zeros(mesh.num_vertices, bool), none)
    cross = transition_faces(mesh, selected)
    junction = face_corners(mesh, cross)
    kept = polygons_of(mesh, ~cross)
    moved = np.asarray(selected, bool).astype(np.int64)  # hole closing zips moved to fixed
    return regenerate(v, kept, junction, models, params, steps, seed, "transform-part", None, moved)
