"""Geometric refinement of a generation, between the V-VAE's vertices and the T-Flow, and
after the T-Flow's faces.

At CPU scale the V-Flow does not learn *where* on the surface an artist's vertices sit (its
latent is a near-blur, docs/experiments.md, Session 8), so the N most probable voxels of its
decoding clump in some cells, leave others empty, and lie about 0.02 off the surface (a
fine-cell width is 0.008). The T-Flow cannot connect such a cloud: the meshes come out as
fragments. Three classical steps fix what the flows leave, each a `generate` param:

- ``vertex_oversample`` k: the V-VAE keeps the k·N most probable voxels, and farthest-point
  sampling (`thin`) keeps N of them, spread over what the V-Flow chose. k = 1 is the paper's
  path (the N most probable).
- ``snap``: every vertex moves onto the plane fitted to its nearest condition points
  (`snap_to_points`): the condition cloud is the surface that the mesh must lie on. The
  result is clipped to the cube, the frame of the flows.
- ``close_holes``: the faces that cut another face are dropped (``drop_self_intersecting``),
  then boundary loops of at most ``max_hole_edges`` edges are closed with minimum-area
  triangles (`lato2.topology.close`), each triangle kept only if it cuts nothing
  (``fill_unit``; `lato2.edit.merge.repair`, the step that editing uses).

`refine_vertices` and `close_surface` apply them as the params say; the monolithic and the
part-wise pipeline both call them.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree

from lato2.config.generate import GenerateConfig
from lato2.edit.merge import repair
from lato2.mesh.polymesh import PolyMesh
from lato2.vflow.condition import farthest_points


def thin(vertices: np.ndarray, n: int) -> np.ndarray:
    """``n`` farthest-point samples of ``vertices [M,3]`` (all of them when M <= n), in the
    order FPS picks them; deterministic (it starts from the point farthest from the mean)."""
    v = np.asarray(vertices, np.float64).reshape(-1, 3)
    if len(v) <= n:
        return v
    idx = farthest_points(torch.as_tensor(v)[None], n)[0].numpy()
    return v[idx]


def snap_to_points(vertices: np.ndarray, points: np.ndarray, k: int = 8) -> np.ndarray:
    """Each vertex projected onto the least-squares plane of its ``k`` nearest ``points``
    (the smallest principal axis of their spread is the plane's normal). It needs no normals,
    so a bare XYZ condition works the same; where the k points span no plane (a line, one
    point) the vertex moves onto their mean along the weakest axis only."""
    v = np.asarray(vertices, np.float64).reshape(-1, 3)
    p = np.asarray(points, np.float64).reshape(-1, 3)
    if not len(v) or not len(p):
        return v
    k = min(k, len(p))
    _, idx = cKDTree(p).query(v, k=k)
    nb = p[np.asarray(idx).reshape(len(v), k)]
    centre = nb.mean(1)
    d = nb - centre[:, None]
    _, vecs = np.linalg.eigh(np.einsum("nki,nkj->nij", d, d))
    normal = vecs[:, :, 0]  # eigh sorts ascending: the direction of least spread
    return v - ((v - centre) * normal).sum(1, keepdims=True) * normal


def refine_vertices(
    candidates: np.ndarray, n: int, points: np.ndarray, cfg: GenerateConfig, thin_count: bool
) -> np.ndarray:
    """The V-VAE's decoded ``candidates`` made into the T-Flow's input: thinned to ``n``
    (when ``thin_count``: count control at decoding) and snapped onto ``points``."""
    v = thin(candidates, n) if thin_count and cfg.vertex_oversample > 1 else candidates
    if not cfg.snap:
        return np.asarray(v)
    # a plane fitted near the cube's faces can carry a vertex just past them (0.5001 on
    # a dev mesh), and the T-Flow takes vertices in [-0.5, 0.5] only
    return np.clip(snap_to_points(v, points, cfg.snap_neighbours), -0.5, 0.5)


def close_surface(mesh: PolyMesh, cfg: GenerateConfig) -> PolyMesh:
    """``mesh`` with its short boundary loops closed (module docstring), when
    ``cfg.close_holes``; its vertices are unchanged."""
    if not cfg.close_holes or not mesh.num_faces:
        return mesh
    v, polys = mesh.vertices, [np.asarray(p, np.int64) for p in mesh.polygons()]
    every = np.ones(len(v), bool)
    new, fill = repair(
        v, [], polys, every, None, cfg.max_hole_edges, cfg.fill_unit, cfg.drop_self_intersecting
    )
    if not fill and len(new) == len(polys):
        return mesh
    return PolyMesh.from_polygons(v, [*new, *fill])
