"""`quality_report`: its keys, and its values on meshes whose answers are known."""

from __future__ import annotations

import json

import numpy as np
from badmeshes import CUBE_QUADS, CUBE_VERTS

from lato2.mesh.manifold import make_edge_manifold
from lato2.mesh.polymesh import PolyMesh
from lato2.mesh.quality import quality_report

KEYS = {"num_vertices", "num_faces", "components", "boundary_edge_share", "non_manifold_edges",
        "non_manifold_vertices", "misoriented_edges", "self_intersecting_faces",
        "small_angle_share", "quad_share"}  # fmt: skip
DRIFT = {"drift_mean", "drift_p99", "surface_drift_mean", "surface_drift_p99"}


def cube() -> PolyMesh:
    return PolyMesh.from_polygons(CUBE_VERTS, CUBE_QUADS)


def grid(n: int = 3) -> PolyMesh:
    """An open n x n grid of quads in the plane z = 0."""
    v = np.array([[x, y, 0] for y in range(n + 1) for x in range(n + 1)], float)
    quads = [[y * (n + 1) + x, y * (n + 1) + x + 1, (y + 1) * (n + 1) + x + 1,
              (y + 1) * (n + 1) + x] for y in range(n) for x in range(n)]  # fmt: skip
    return PolyMesh.from_polygons(v, quads)


def two_cubes() -> PolyMesh:
    """Two cubes that share one edge (four quads on it)."""
    return PolyMesh.from_polygons(
        np.concatenate([CUBE_VERTS, CUBE_VERTS + [0.0, 1.0, 1.0]]),
        CUBE_QUADS + [[i + 8 for i in q] for q in CUBE_QUADS],
    ).welded()


def test_a_cube() -> None:
    r = quality_report(cube())
    assert set(r) == KEYS
    json.dumps(r, allow_nan=False)  # plain ints and floats
    assert r["num_vertices"] == 8 and r["num_faces"] == 6 and r["components"] == 1
    assert r["boundary_edge_share"] == 0.0 and r["quad_share"] == 1.0
    assert r["non_manifold_edges"] == r["non_manifold_vertices"] == r["misoriented_edges"] == 0
    assert r["self_intersecting_faces"] == 0 and r["small_angle_share"] == 0.0


def test_an_open_grid_has_boundary_edges() -> None:
    r = quality_report(grid(3))
    assert r["boundary_edge_share"] == 12 / 24 and r["components"] == 1
    assert r["non_manifold_edges"] == r["non_manifold_vertices"] == 0


def test_two_cubes_on_one_edge_before_and_after_repair() -> None:
    before = quality_report(two_cubes())
    assert before["non_manifold_edges"] == 1 and before["components"] == 1
    after = quality_report(make_edge_manifold(two_cubes())[0])
    assert after["non_manifold_edges"] == after["non_manifold_vertices"] == 0


def test_a_bow_tie_is_two_components_and_a_non_manifold_vertex() -> None:
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [-1, 0, 0], [-1, -1, 0]], float)
    r = quality_report(PolyMesh.from_polygons(v, [[0, 1, 2], [0, 3, 4]]))
    assert r["components"] == 2 and r["non_manifold_vertices"] == 1


def test_slivers_and_self_intersections() -> None:
    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, 0.01, 0], [0, 0, 1], [1, 0, 1], [0, 1, 1]], float)
    slivers = quality_report(PolyMesh.from_polygons(v, [[0, 1, 2], [3, 4, 5]]))
    assert slivers["small_angle_share"] == 0.5
    # a triangle through the middle of another, sharing no vertex
    v = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0], [0.5, 0.5, -1], [0.5, 0.5, 1], [3, 3, 0]], float)
    r = quality_report(PolyMesh.from_polygons(v, [[0, 1, 2], [3, 4, 5]]))
    assert r["self_intersecting_faces"] == 2


def test_drift_against_its_own_vertices_and_shifted_points() -> None:
    mesh = grid(8)
    own = quality_report(mesh, mesh.vertices)
    assert set(own) == KEYS | DRIFT
    assert own["drift_mean"] == 0.0 == own["drift_p99"]
    assert own["surface_drift_p99"] < 0.1  # mid-face points are at most half a cell away
    dense = np.array([[x, y, 0] for x in np.linspace(0, 8, 161) for y in np.linspace(0, 8, 161)])
    assert quality_report(mesh, dense)["surface_drift_p99"] < 0.005
    shifted = quality_report(mesh, mesh.vertices + [0.0, 0.0, 0.5])
    diag = np.linalg.norm([8.0, 8.0, 0.0])
    assert np.isclose(shifted["drift_mean"], 0.5 / diag) and shifted["surface_drift_mean"] > 0
    assert quality_report(mesh, mesh.vertices) == own  # deterministic surface samples
