"""Mesh-versus-mesh surface metrics (the paper's Table 1/2): CD-L1, CD-L2, HD and |NC|.

Each mesh is sampled with ``num_points`` area-weighted surface points carrying their face
normals; the point sets are compared with the definitions in ``lato2.metrics.distance``, and
  |NC| = ( mean_{a} |n_a · n_{nn_B(a)}| + mean_{b} |n_b · n_{nn_A(b)}| ) / 2,
the absolute value making it blind to face orientation.

Sampling streams: each mesh draws from ``rng_for(seed, "surface", sha256(vertices, triangles))``
so its samples depend on the seed and on that mesh only. Hence the scores are exactly
symmetric, byte-identical meshes score CD = HD = 0 and |NC| = 1 exactly, and two *different*
meshes are always sampled independently: a prediction that reuses the ground truth's face list
gains nothing from it (shared random numbers would pair up corresponding triangles and push its
CD below the sampling noise floor).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from lato2.metrics.distance import NearestPairs
from lato2.metrics.sampling import MeshLike, as_triangles, normalize_unit_box, sample_surface
from lato2.metrics.scores import Scores
from lato2.utils.seeding import rng_for


@dataclass(frozen=True)
class SurfaceScores(Scores):
    cd_l1: float
    cd_l2: float
    hd: float
    nc: float


def _abs_cos(n_src: np.ndarray, n_dst: np.ndarray, idx: np.ndarray) -> float:
    return float(np.abs(np.einsum("ij,ij->i", n_src, n_dst[idx])).mean())


def _base_seed(seed: int | np.random.Generator) -> int:
    if isinstance(seed, np.random.Generator):
        return int(seed.integers(2**63))
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed must be an int or numpy Generator, got {type(seed).__name__}")
    return int(seed)


def mesh_stream(seed: int, vertices: np.ndarray, triangles: np.ndarray) -> np.random.Generator:
    """The sampling stream of one mesh: a function of the seed and of the mesh's bytes."""
    h = hashlib.sha256(np.ascontiguousarray(vertices, np.float64).tobytes())
    h.update(np.ascontiguousarray(triangles, np.int64).tobytes())
    return rng_for(seed, "surface", h.hexdigest())


def surface_metrics(
    pred: MeshLike,
    gt: MeshLike,
    num_points: int = 10000,
    seed: int | np.random.Generator = 0,
    normalize: bool = False,
) -> SurfaceScores:
    """CD-L1, CD-L2, HD and |NC| between two meshes, in the units of their vertices.

    Meshes are expected in [-0.5, 0.5]^3 already; ``normalize=True`` first maps *each* mesh by
    its own bounding-box centre and largest extent. An int ``seed`` makes the result a pure
    function of the inputs; a Generator is advanced by one integer draw that becomes the seed.
    Empty meshes and meshes of zero area raise ValueError.
    """
    if isinstance(num_points, bool) or not isinstance(num_points, (int, np.integer)):
        raise ValueError(f"num_points must be an int, got {num_points!r}")
    if num_points <= 0:
        raise ValueError(f"num_points must be positive, got {num_points}")
    base = _base_seed(seed)
    vp, tp = as_triangles(pred, "pred")
    vg, tg = as_triangles(gt, "gt")
    if normalize:
        vp, vg = normalize_unit_box(vp, "pred"), normalize_unit_box(vg, "gt")
    n = int(num_points)
    pa, na = sample_surface(vp, tp, n, mesh_stream(base, vp, tp), "pred")
    pb, nb = sample_surface(vg, tg, n, mesh_stream(base, vg, tg), "gt")
    nn = NearestPairs.between(pa, pb)
    nc = 0.5 * (_abs_cos(na, nb, nn.i_ab) + _abs_cos(nb, na, nn.i_ba))
    return SurfaceScores(cd_l1=nn.cd_l1, cd_l2=nn.cd_l2, hd=nn.hd, nc=nc)
