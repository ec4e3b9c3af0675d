"""Geometric refinement of a generation, between the V-VAE's vertices and the T-Flow, and
after the T-Flow's faces.

At CPU scale the V-Flow does not learn *where* on the surface an artist's vertices sit (its
latent is a near-blur, docs/experiments.md, "Why the V-Flow learns nothing mesh-specific"),
so the N most probable voxels of its decoding clump in some cells, leave others empty, and
lie a few fine cells off the surface. The T-Flow cannot connect such a cloud: the meshes
come out as fragments. Three classical steps fix what the flows leave, each a `generate`
param:

- ``vertex_oversample`` k: the V-VAE keeps the k·N most probable voxels, and farthest-point
  sampling (`thin`) keeps N of them, spread over what the V-Flow chose. k = 1 is the paper's
  path (the N most probable).
- ``snap``: every vertex moves onto the plane fitted to its nearest condition points, and
  no farther along it than those points reach (`snap_to_points`): the condition cloud is
  the surface that the mesh must lie on. The result is clipped to the cube, the frame of
  the flows.
- ``spread_iterations``: vertices closer to a neighbour than the local spacing push apart
  along the surface and are snapped again (`spread`), so that clumps open up before the
  T-Flow connects them.
- ``close.close_holes``: the faces that lean away from the condition's surface are dropped
  (``min_normal_agreement``: the mean |cos| between a face's normal and those of the
  condition points nearest it; a low threshold, 0.4, since the vertices of a dropped face
  can end on no face),
  then the surface is closed as ``close`` says (`lato2.topology.repair`, the closing that
  editing uses: the faces that cut another face dropped, boundary loops of at most
  ``close.max_hole_edges`` edges closed with minimum-area triangles that cut nothing, and
  ``close.regrow_rounds`` times the faces that block a hole's fill dropped and the hole
  closed again); ``close.centre_fill`` closes what is still open with a fan from a new
  centre vertex, snapped onto the condition (`lato2.topology.fans`); ``off_surface`` leaves
  out every face, the T-Flow's, a fill or a fan, that leaves the condition's surface
  (`lato2.topology.off_surface`), so a gap of the cloud (a torus's hole) stays open; then
  triangle pairs are flipped toward the
  condition's normals (``normal_flip_passes``, `lato2.topology.flips`). A loop that runs
  along the condition's own boundary (``close.open_rim_share`` of its vertices near a point
  whose neighbourhood is a half-disc: `sheet_rim`, `lato2.topology.point_boundary`) is an
  open sheet's rim, and none of these fill it: an open surface stays open.

`refine_vertices` and `close_surface` apply them as the params say; the monolithic and the
part-wise pipeline both call them.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree

from lato2.config.generate import GenerateConfig
from lato2.mesh.polymesh import PolyMesh
from lato2.topology.close import half_edges
from lato2.topology.fans import centre_fans
from lato2.topology.flips import agreement_at, normal_flips
from lato2.topology.off_surface import PointSupport
from lato2.topology.point_boundary import boundary_points, near_points
from lato2.topology.repair import repair
from lato2.vflow.condition import farthest_points


def thin(vertices: np.ndarray, n: int) -> np.ndarray:
    """``n`` farthest-point samples of ``vertices [M,3]`` (all of them when M <= n), in the
    order FPS picks them; deterministic (it starts from the point farthest from the mean)."""
    v = np.asarray(vertices, np.float64).reshape(-1, 3)
    if len(v) <= n:
        return v
    idx = farthest_points(torch.as_tensor(v)[None], n)[0].numpy()
    return v[idx]


def local_planes(points: np.ndarray, queries: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The least-squares plane of each query's ``k`` nearest ``points``: its centre ``[Q,3]``
    and unit normal ``[Q,3]`` (the smallest principal axis of their spread, unsigned)."""
    return plane_of(nearest(points, queries, k)[1])


def nearest(points: np.ndarray, queries: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices ``[Q,k]`` and positions ``[Q,k,3]`` of each query's ``k`` nearest points."""
    k = min(k, len(points))
    idx = np.asarray(cKDTree(points).query(queries, k=k)[1]).reshape(len(queries), k)
    return idx, points[idx]


def plane_of(nb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The least-squares plane of each row of points ``[Q,k,3]``: centre and unit normal."""
    centre = nb.mean(1)
    d = nb - centre[:, None]
    _, vecs = np.linalg.eigh(np.einsum("nki,nkj->nij", d, d))
    return centre, vecs[:, :, 0]  # eigh sorts ascending: the direction of least spread


def snap_to_points(
    vertices: np.ndarray,
    points: np.ndarray,
    k: int = 8,
    normals: np.ndarray | None = None,
    facing: float = 0.7,
) -> np.ndarray:
    """Each vertex projected onto the least-squares plane of its ``k`` nearest ``points``
    (`local_planes`). It needs no normals, so a bare XYZ condition works the same; where the
    k points span no plane (a line, one point) the vertex moves onto their mean along the
    weakest axis only. A vertex that the plane puts beyond the points that made it (past a
    fin's tip, across a gap) would sit off the surface: its offset along the plane is cut to
    their reach (the distance of the farthest of them from their centre), so it ends at most
    one neighbourhood past the last point.

    With (oriented) ``normals``, the plane is that of the nearest points that face the way
    the nearest one does (cos >= ``facing``): their mean, and their mean normal. On a thin
    part the k nearest points lie on both sides, and their PCA plane is the mid-plane
    between them (or across them), which puts the vertex inside the part; near a crease it
    is a plane between the two faces. The normals tell the sides apart: on the dev set they
    raise |NC| and lower CD-L1, and |cos| instead of cos joins the two sides of a thin part
    again (docs/experiments.md, "Snapping with the condition's normals")."""
    v = np.asarray(vertices, np.float64).reshape(-1, 3)
    p = np.asarray(points, np.float64).reshape(-1, 3)
    if not len(v) or not len(p):
        return v
    idx, nb = nearest(p, v, k)
    if normals is None:
        w = np.ones(idx.shape)
        centre, normal = plane_of(nb)
    else:
        nn = point_normals(p, normals, k)[idx]
        w = (np.einsum("vkc,vc->vk", nn, nn[:, 0]) >= facing).astype(np.float64)
        w[:, 0] = 1.0  # the nearest point always counts (even with a zero normal)
        centre = (nb * w[..., None]).sum(1) / w.sum(1, keepdims=True)
        normal = (nn * w[..., None]).sum(1)
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    out = v - ((v - centre) * normal).sum(1, keepdims=True) * normal
    reach = (np.linalg.norm(nb - centre[:, None], axis=2) * w).max(1)
    along = np.linalg.norm(out - centre, axis=1)
    far = along > reach
    out[far] = centre[far] + (out[far] - centre[far]) * (reach[far] / along[far])[:, None]
    return out


def spread(
    vertices: np.ndarray,
    points: np.ndarray,
    normals: np.ndarray | None,
    iterations: int,
    step: float = 0.5,
    neighbours: int = 6,
    snap_neighbours: int = 8,
) -> np.ndarray:
    """``vertices [N,3]`` pushed apart where they crowd, kept on the condition ``points``.

    Each round, a vertex's ``neighbours`` nearest vertices that are closer than its local
    spacing h (the median of those neighbours' own nearest-vertex distances) push it away by
    ``step`` x (h - d) each, averaged over the neighbours; then every vertex is snapped onto
    the condition again (`snap_to_points`). A vertex with no neighbour inside h does not move,
    so an even set is a fixed point: the step only opens clumps, it does not smooth.

    Why: the V-VAE decodes cell by cell, and snapping projects neighbouring cells' vertices
    onto one plane, so generated vertex sets have pairs far closer than the set's spacing
    next to gaps. The T-Flow learnt on artists' vertices, which never crowd like that; it
    joins such a clump with slivers and folds. On the dev set, 3 rounds raise |NC| and lower
    the boundary-edge share, while the plain Laplacian (move to the neighbours' mean) shrinks
    thin parts and leaves many vertices on no face (docs/experiments.md, "Why spread the
    vertices"). Coincident vertices part along a tangent, the lower index one
    way and the higher the other, so the result is deterministic."""
    v = np.asarray(vertices, np.float64).reshape(-1, 3).copy()
    p = np.asarray(points, np.float64).reshape(-1, 3)
    k = min(neighbours, len(v) - 1)
    if iterations <= 0 or k < 1 or not len(p):
        return v
    for _ in range(iterations):
        d, idx = cKDTree(v).query(v, k=k + 1)
        d, idx = d[:, 1:], idx[:, 1:]
        h = np.median(d[:, 0][idx], axis=1)
        away = v[:, None] - v[idx]  # [N,k,3]; its length is d, the push's divisor
        tiny = d <= 1e-9 * max(float(np.abs(v).max()), 1.0)
        if tiny.any():  # coincident: part along the local plane's first tangent (length 1)
            _, normal = local_planes(p, v, snap_neighbours)
            tangent = np.cross(normal, np.eye(3)[np.argmin(np.abs(normal), axis=1)])
            tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
            sign = np.where(idx > np.arange(len(v))[:, None], -1.0, 1.0)
            away = np.where(tiny[..., None], sign[..., None] * tangent[:, None], away)
        gap = np.where(tiny, 0.0, d)
        push = np.clip(h[:, None] - gap, 0.0, None) / np.where(tiny, 1.0, d)
        v = v + step * (away * push[..., None]).sum(1) / k
        v = np.clip(snap_to_points(v, p, snap_neighbours, normals), -0.5, 0.5)
    return v


def point_normals(points: np.ndarray, normals: np.ndarray | None, k: int = 8) -> np.ndarray:
    """Unit normals of the condition ``points``: the given ``normals`` where they are finite
    and non-zero, else those of the plane of each point's ``k`` nearest (`local_planes`), so
    that a bare XYZ cloud gets them too (unsigned, which is all `normal_agreement` needs)."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    n = None if normals is None else np.asarray(normals, np.float64).reshape(-1, 3)
    if n is None or len(n) != len(p):
        return local_planes(p, p, k)[1]
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    bad = ~(np.isfinite(norm[:, 0]) & (norm[:, 0] > 0))
    n = n / np.where(bad[:, None], 1.0, norm)
    if bad.any():
        n[bad] = local_planes(p, p[bad], k)[1]
    return n


def normal_agreement(
    mesh: PolyMesh, points: np.ndarray, normals: np.ndarray, k: int = 8
) -> np.ndarray:
    """``[F]`` in [0, 1]: per polygon, the mean |cos| between its normal and the unit
    ``normals`` of the ``k`` condition ``points`` nearest its centroid. A face that lies in
    the condition's surface scores near 1; one that spans across it (a flap, a fold, a face
    from one side of a thin part to the other) scores low."""
    if not mesh.num_faces or not len(points):
        return np.ones(mesh.num_faces)
    tree = cKDTree(points)
    return agreement_at(
        mesh.face_centroids(), mesh.face_normals(), tree, normals, min(k, len(points))
    )


def refine_vertices(
    candidates: np.ndarray,
    n: int,
    points: np.ndarray,
    cfg: GenerateConfig,
    thin_count: bool,
    normals: np.ndarray | None = None,
) -> np.ndarray:
    """The V-VAE's decoded ``candidates`` made into the T-Flow's input: thinned to ``n``
    (when ``thin_count``: count control at decoding) and snapped onto ``points`` (with their
    ``normals`` when the condition has them), then spread where they crowd (`spread`); a
    vertex that lands on another is dropped."""
    v = thin(candidates, n) if thin_count and cfg.vertex_oversample > 1 else candidates
    if not cfg.snap:
        return np.asarray(v)
    # a plane fitted near the cube's faces can carry a vertex just past them (seen on a dev
    # mesh), and the T-Flow takes vertices in [-0.5, 0.5] only
    v = np.clip(snap_to_points(v, points, cfg.snap_neighbours, normals), -0.5, 0.5)
    v = spread(v, points, normals, cfg.spread_iterations, snap_neighbours=cfg.snap_neighbours)
    # vertices on one ray past the points' reach end at one place: keep the first of each
    _, first = np.unique(v, axis=0, return_index=True)
    return v if len(first) == len(v) else v[np.sort(first)]


def sheet_rim(
    vertices: np.ndarray,
    polygons: list[np.ndarray],
    points: np.ndarray,
    normals: np.ndarray | None,
) -> np.ndarray | None:
    """``[V]`` bool: the ``vertices`` on the condition's own boundary, i.e. within the mesh's
    median edge length of a condition point whose neighbourhood is a half-disc
    (`boundary_points`, vetoed by the given oriented ``normals`` on thin parts); None when
    the condition has no boundary (a closed surface), which leaves the closing as it was.
    A generated sheet's outer vertices lie up to about one edge inside the condition's rim,
    hence the tolerance; a hole inside the sheet lies farther from it."""
    flags = boundary_points(points, normals)
    if not flags.any() or not polygons:
        return None
    he = half_edges(polygons)
    tol = float(np.median(np.linalg.norm(vertices[he[:, 0]] - vertices[he[:, 1]], axis=1)))
    return near_points(vertices, points[flags], tol)


def close_surface(
    mesh: PolyMesh,
    cfg: GenerateConfig,
    points: np.ndarray | None = None,
    normals: np.ndarray | None = None,
) -> PolyMesh:
    """``mesh`` made into a surface (module docstring), when ``cfg.close.close_holes``: with
    the condition ``points`` (and their ``normals``, estimated when None) the faces whose
    `normal_agreement` is below ``cfg.min_normal_agreement`` are dropped first (unless that
    is every face: a mesh that disagrees with the condition everywhere says more about the
    condition's normals than about the mesh, and no faces at all is the worse output); then the
    faces that cut another face, then the holes are closed (with the points and
    ``cfg.close.open_rim_share`` > 0, the loops along the condition's own boundary,
    `sheet_rim`, are an open sheet's rim and stay open) and, ``cfg.close.regrow_rounds``
    times, reopened where a fold blocks their fill (`lato2.topology.repair`, over every
    vertex and without parts); with ``cfg.close.centre_fill`` the holes still open get a fan
    from a new centre vertex (`lato2.topology.fans.centre_fans`; the only vertices added,
    after the others, snapped onto the condition); last, with the points,
    ``cfg.normal_flip_passes`` passes of `normal_flips`. With the points and
    ``cfg.off_surface`` > 0, a face that leaves the condition's surface (`PointSupport.off`:
    across the hole of a torus, between two fins) is left out wherever it comes from: the
    T-Flow's before the closing, the fills and fans after it, so such a gap stays open. The
    given vertices are unchanged."""
    close = cfg.close
    if not close.close_holes or not mesh.num_faces:
        return mesh
    v, polys = mesh.vertices, [np.asarray(p, np.int64) for p in mesh.polygons()]
    p = None if points is None else np.asarray(points, np.float64).reshape(-1, 3)
    guided = p is not None and len(p) > 0
    nrm = point_normals(p, normals, cfg.snap_neighbours) if guided else None
    if guided and cfg.min_normal_agreement > 0:
        score = normal_agreement(mesh, p, nrm, cfg.snap_neighbours)
        if (score >= cfg.min_normal_agreement).any():  # all off: the normals are suspect
            polys = [q for q, s in zip(polys, score, strict=True) if s >= cfg.min_normal_agreement]
    support = PointSupport(p, cfg.snap_neighbours) if guided and cfg.off_surface > 0 else None
    if support is not None:
        polys = support.keep(v, polys, cfg.off_surface)
    every = np.ones(len(v), bool)
    rim = sheet_rim(v, polys, p, normals) if guided and close.open_rim_share > 0 else None
    new, fill = repair(v, [], polys, every, None, close, open_at=rim)
    if support is not None:
        fill = support.keep(v, fill, cfg.off_surface)
    if close.centre_fill:

        def onto_condition(c: np.ndarray) -> np.ndarray:  # a fan follows the surface then
            return np.clip(snap_to_points(c, p, cfg.snap_neighbours, nrm), -0.5, 0.5)

        # centres on the condition first; where such a fan cuts a face, the plain centroid
        for place in (onto_condition, None) if guided else (None,):
            grown = len(v) - len(every)  # the first pass's centres, on no rim
            every = np.r_[every, np.ones(grown, bool)]
            rim = None if rim is None else np.r_[rim, np.zeros(grown, bool)]
            extra, fans = centre_fans(
                v, [*new, *fill], every, close.max_hole_edges, rim, close.open_rim_share, place
            )
            v = np.r_[v, extra]
            fill = [*fill, *(support.keep(v, fans, cfg.off_surface) if support else fans)]
    out = (
        mesh
        if not fill and len(new) == mesh.num_faces
        else PolyMesh.from_polygons(v, [*new, *fill])
    )
    if guided and cfg.normal_flip_passes > 0:
        out = normal_flips(out, p, nrm, cfg.snap_neighbours, cfg.normal_flip_passes)
    return out
