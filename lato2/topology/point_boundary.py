"""The boundary of a sampled surface, estimated from its points: where an open sheet ends.

A point inside a surface has neighbours all around it in its tangent plane; a point on the
surface's rim has them on one side only (a half-disc). `boundary_points` flags the points
whose neighbourhood is such a half-disc, so that the closing after generation
(`lato2.topology.repair`, ``open_at``) can leave an open sheet's own rim open instead of
capping it into a closed shell. `near_points` marks the mesh vertices that lie on that rim.

Per point: its ``k`` nearest points, their least-squares (PCA) tangent plane, their
directions in that plane. The point is flagged when both (i) the widest angle between
consecutive directions is more than ``gap_deg`` and (ii) the neighbours' centroid, in the
plane, is off the point by more than ``offset`` x the neighbourhood radius (the k-th
distance), and (iii) the neighbourhood is flat: its least spread is at most ``flatness`` x the
middle one (a cone's apex or a tight bend also has its neighbours to one side, but not in
a plane). A half-disc has a 180 degree gap and its centroid at 4/(3 pi) = 0.42 of the
radius; a full disc of k random points rarely has either (k = 32: a 120 degree gap in about
one interior point in 10^4), and asking for both makes a false flag rarer still. Both tests are scale-free (the neighbourhood is the k nearest), so
density changes do not matter. Then a flagged point with fewer than ``support`` flagged
points among its k nearest is cleared: a rim is a band of flags, noise is isolated ones.

A crease or corner of a closed surface projects its faces all around the point (a cube's
edge: the two faces on either side of the edge line), so it is not flagged. A thin closed
part (thinner than the neighbourhood) does look like a rim from either side; with oriented
``normals`` a point that has a neighbour facing the other way (cos < ``-facing``) is
therefore never flagged. One-sided sheets have no such neighbour; a condition whose normals
are inconsistent loses flags there, which only falls back to closing its holes.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def boundary_points(
    points: np.ndarray,
    normals: np.ndarray | None = None,
    k: int = 32,
    gap_deg: float = 120.0,
    offset: float = 0.25,
    support: int = 3,
    facing: float = 0.5,
    flatness: float = 0.06,
) -> np.ndarray:
    """``[P]`` bool: the ``points [P,3]`` that lie on the sampled surface's boundary (module
    docstring). ``normals [P,3]`` (oriented; None, or zero rows, for none) veto the points
    of thin parts. Fewer than 6 points: none is flagged."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    n_pts = len(p)
    k = min(int(k), n_pts - 1)
    if k < 5:
        return np.zeros(n_pts, bool)
    tree = cKDTree(p)
    dist, idx = tree.query(p, k=k + 1)
    idx = idx[:, 1:]  # the point itself (or a duplicate of it) comes first
    rel = p[idx] - p[:, None]  # [P,k,3]
    centred = rel - rel.mean(1, keepdims=True)
    spread, axes = np.linalg.eigh(np.einsum("pki,pkj->pij", centred, centred))
    t1, t2 = axes[:, :, 2], axes[:, :, 1]  # the two directions of most spread
    u = np.einsum("pkc,pc->pk", rel, t1)
    w = np.einsum("pkc,pc->pk", rel, t2)
    ang = np.sort(np.arctan2(w, u), axis=1)
    gaps = np.diff(ang, axis=1, append=ang[:, :1] + 2 * np.pi)
    radius = np.maximum(dist[:, -1], 1e-12)
    shift = np.hypot(u.mean(1), w.mean(1)) / radius
    flat = spread[:, 0] <= flatness * np.maximum(spread[:, 1], 1e-30)
    flag = (gaps.max(1) > np.deg2rad(gap_deg)) & (shift > offset) & flat
    if normals is not None:
        nrm = np.asarray(normals, np.float64).reshape(-1, 3)
        if len(nrm) == n_pts:
            length = np.linalg.norm(nrm, axis=1, keepdims=True)
            unit = np.where(length > 0, nrm / np.maximum(length, 1e-12), 0.0)
            cos = np.einsum("pkc,pc->pk", unit[idx], unit)
            flag &= ~(cos < -facing).any(1)
    if support > 0 and flag.any():
        flag &= flag[idx].sum(1) >= support
    return flag


def near_points(vertices: np.ndarray, points: np.ndarray, tol: float) -> np.ndarray:
    """``[V]`` bool: the ``vertices`` within ``tol`` of one of ``points`` (none when there
    are no points)."""
    v = np.asarray(vertices, np.float64).reshape(-1, 3)
    q = np.asarray(points, np.float64).reshape(-1, 3)
    if not len(q) or not len(v):
        return np.zeros(len(v), bool)
    d, _ = cKDTree(q).query(v, k=1)
    return d <= tol
