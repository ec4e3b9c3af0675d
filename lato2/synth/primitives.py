"""Welded, outward-oriented primitive meshes built with numpy.

Every primitive is closed (unless a cap is left open), shares its seam vertices (no duplicates) and winds each polygon
counter-clockwise seen from outside, so later stages get consistent normals and a clean
polygon edge set. All are centred at the origin, roughly unit size, with the z axis as the
"long" axis that twist/bend/taper act on.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from lato2.mesh.polymesh import PolyMesh

CapStyle = Literal["ngon", "fan", "none"]


def _check(name: str, value: int, minimum: int) -> None:
    if int(value) != value or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")


def _band_quads(rows: int, cols: int, wrap_rows: bool = False) -> np.ndarray:
    """Quads of a (rows x cols) vertex lattice indexed r*cols + c, columns wrapping around.

    Quad (r,c),(r,c+1),(r+1,c+1),(r+1,c): +c then +r, which is outward when the column
    direction crossed with the row direction points out of the surface.
    """
    nr = rows if wrap_rows else rows - 1
    r, c = np.meshgrid(np.arange(nr), np.arange(cols), indexing="ij")
    r1, c1 = (r + 1) % rows, (c + 1) % cols
    return np.stack([r * cols + c, r * cols + c1, r1 * cols + c1, r1 * cols + c], -1).reshape(-1, 4)


def _ring(segments: int, radius: float | np.ndarray, z: float | np.ndarray) -> np.ndarray:
    """[rings*segments,3] circles at heights ``z``; angle increases counter-clockwise from +x."""
    theta = 2.0 * np.pi * np.arange(segments) / segments
    radius, z = np.broadcast_arrays(np.atleast_1d(radius), np.atleast_1d(z))
    x = radius[:, None] * np.cos(theta)[None]
    y = radius[:, None] * np.sin(theta)[None]
    return np.stack([x, y, np.broadcast_to(z[:, None], x.shape)], -1).reshape(-1, 3)


def _cap(
    ring_start: int, segments: int, top: bool, style: CapStyle, centre: int
) -> list[np.ndarray]:
    """Close a ring: one n-gon, a triangle fan around vertex ``centre``, or leave it open."""
    if style not in ("ngon", "fan", "none"):
        raise ValueError(f"cap must be 'ngon', 'fan' or 'none', got {style!r}")
    ring = ring_start + np.arange(segments)
    if style == "none":
        return []
    if style == "ngon":
        return [ring if top else ring[::-1]]
    nxt = np.roll(ring, -1)
    c = np.full(segments, centre)
    tris = np.stack([c, ring, nxt] if top else [c, nxt, ring], -1)
    return list(tris)


def _from_parts(vertices: np.ndarray, *faces: np.ndarray | list[np.ndarray]) -> PolyMesh:
    polys: list[np.ndarray] = []
    for f in faces:
        polys.extend(list(f))
    return PolyMesh.from_polygons(vertices, polys)


def cube(n: int = 1) -> PolyMesh:
    """Unit cube [-0.5,0.5]^3 with an n x n quad grid on each side (6n^2 + 2 vertices)."""
    _check("n", n, 1)
    # (normal axis, sign, u axis, v axis) with u x v = outward normal.
    sides = [(0, 1, 1, 2), (0, -1, 2, 1), (1, 1, 2, 0), (1, -1, 0, 2), (2, 1, 0, 1), (2, -1, 1, 0)]
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    lattice, quads = [], []
    for axis, sign, u, v in sides:
        p = np.zeros((n + 1, n + 1, 3), np.int64)
        p[..., axis] = n if sign > 0 else 0
        p[..., u], p[..., v] = i, j
        base = len(lattice) * (n + 1) ** 2
        lattice.append(p.reshape(-1, 3))
        a = base + i[:-1, :-1] * (n + 1) + j[:-1, :-1]
        quads.append(np.stack([a, a + n + 1, a + n + 2, a + 1], -1).reshape(-1, 4))
    # Weld on exact integer lattice coordinates: shared edges/corners become one vertex.
    uniq, inverse = np.unique(np.concatenate(lattice), axis=0, return_inverse=True)
    faces = inverse.reshape(-1)[np.concatenate(quads)]
    return PolyMesh.from_polygons(uniq / n - 0.5, faces)


def cylinder(segments: int = 16, rings: int = 1, cap: CapStyle = "ngon") -> PolyMesh:
    """Radius 0.5, height 1 along z; quad sides in ``rings`` bands; n-gon, fan or no caps."""
    _check("segments", segments, 3)
    _check("rings", rings, 1)
    z = -0.5 + np.arange(rings + 1) / rings
    v = _ring(segments, 0.5, z)
    sides = _band_quads(rings + 1, segments)
    top_start = rings * segments
    if cap == "fan":
        v = np.concatenate([v, [[0.0, 0.0, -0.5], [0.0, 0.0, 0.5]]])
    nb, nt = len(v) - 2, len(v) - 1
    return _from_parts(
        v, sides, _cap(0, segments, False, cap, nb), _cap(top_start, segments, True, cap, nt)
    )


def cone(segments: int = 16, rings: int = 1, cap: CapStyle = "ngon") -> PolyMesh:
    """Base radius 0.5 at z=-0.5, apex at z=+0.5; quad bands and a triangle fan at the apex.

    ``cap="none"`` leaves the base open (a boundary loop, like many authored meshes)."""
    _check("segments", segments, 3)
    _check("rings", rings, 1)
    k = np.arange(rings)
    v = _ring(segments, 0.5 * (1.0 - k / rings), -0.5 + k / rings)
    sides = _band_quads(rings, segments) if rings > 1 else np.zeros((0, 4), np.int64)
    apex = len(v)
    v = np.concatenate([v, [[0.0, 0.0, 0.5]]])
    last = (rings - 1) * segments + np.arange(segments)
    tip = np.stack([last, np.roll(last, -1), np.full(segments, apex)], -1)
    if cap == "fan":
        v = np.concatenate([v, [[0.0, 0.0, -0.5]]])
    return _from_parts(v, sides, tip, _cap(0, segments, False, cap, len(v) - 1))


def uv_sphere(segments: int = 16, rings: int = 8) -> PolyMesh:
    """Diameter 1; quads between latitude rings, triangle fans at the two poles."""
    _check("segments", segments, 3)
    _check("rings", rings, 2)
    phi = np.pi * np.arange(1, rings) / rings  # polar angle from the south pole
    v = _ring(segments, 0.5 * np.sin(phi), -0.5 * np.cos(phi))
    quads = _band_quads(rings - 1, segments) if rings > 2 else np.zeros((0, 4), np.int64)
    south, north = len(v), len(v) + 1
    v = np.concatenate([v, [[0.0, 0.0, -0.5], [0.0, 0.0, 0.5]]])
    first = np.arange(segments)
    last = (rings - 2) * segments + first
    s_tri = np.stack([np.full(segments, south), np.roll(first, -1), first], -1)
    n_tri = np.stack([last, np.roll(last, -1), np.full(segments, north)], -1)
    return _from_parts(v, quads, s_tri, n_tri)


def torus(major: int = 24, minor: int = 12, tube_ratio: float = 0.3) -> PolyMesh:
    """All-quad torus around z: ``major`` segments around the ring, ``minor`` around the tube."""
    _check("major", major, 3)
    _check("minor", minor, 3)
    if not 0.0 < tube_ratio < 1.0:
        raise ValueError(f"tube_ratio must be in (0, 1), got {tube_ratio!r}")
    big = 0.5 / (1.0 + tube_ratio)  # outer radius 0.5
    small = big * tube_ratio
    theta = 2.0 * np.pi * np.arange(major) / major
    phi = 2.0 * np.pi * np.arange(minor) / minor
    t, p = np.meshgrid(theta, phi, indexing="ij")
    rad = big + small * np.cos(p)
    v = np.stack([rad * np.cos(t), rad * np.sin(t), small * np.sin(p)], -1).reshape(-1, 3)
    # Vertex (i,j) = i*minor + j; d/dtheta x d/dphi points out of the tube.
    quads = _band_quads(major, minor, wrap_rows=True)[:, [0, 3, 2, 1]]
    return PolyMesh.from_polygons(v, quads)


def icosahedron() -> PolyMesh:
    """Regular icosahedron inscribed in the sphere of diameter 1 (12 vertices, 20 triangles)."""
    g = (1.0 + 5.0**0.5) / 2.0
    v = np.array(
        [[-1, g, 0], [1, g, 0], [-1, -g, 0], [1, -g, 0], [0, -1, g], [0, 1, g]]
        + [[0, -1, -g], [0, 1, -g], [g, 0, -1], [g, 0, 1], [-g, 0, -1], [-g, 0, 1]],
        dtype=np.float64,
    )
    v *= 0.5 / np.linalg.norm(v[0])
    f = np.array(
        [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4]]
        + [[11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8]]
        + [[3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]],
        dtype=np.int64,
    )
    return PolyMesh.from_triangles(v, f)


def vertex_count(kind: str, **params: int) -> int:
    """Vertices a primitive will have, without building it (used to respect the budget)."""
    if kind == "cube":
        return 6 * params["n"] ** 2 + 2
    fan = 1 if params.get("cap") == "fan" else 0
    if kind == "cylinder":
        return params["segments"] * (params["rings"] + 1) + 2 * fan
    if kind == "cone":
        return params["segments"] * params["rings"] + 1 + fan
    if kind == "uv_sphere":
        return params["segments"] * (params["rings"] - 1) + 2
    if kind == "torus":
        return params["major"] * params["minor"]
    if kind == "icosahedron":
        return 12
    raise ValueError(f"unknown primitive {kind!r}")
