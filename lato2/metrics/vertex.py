"""Vertex-set metrics at the finest grid (V-VAE reconstruction quality).

Occupancy: both vertex sets are quantised to fine cells (``lato2.grid.voxelize``) and compared
as sets of cells: precision, recall, F1 and IoU (conventions of ``lato2.metrics.sets``: both
empty -> 1, exactly one empty -> 0). Geometry: CD-L1 and HD (``lato2.metrics.distance``) on
the vertex positions themselves; both empty -> 0, exactly one empty -> +inf (the distance to an
empty set), which JSON writers must treat as a failed reconstruction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lato2.grid import cell_centers, voxelize
from lato2.metrics.distance import NearestPairs, as_points
from lato2.metrics.scores import Scores
from lato2.metrics.sets import set_prf

_CUBE_TOL = 1e-9


@dataclass(frozen=True)
class VertexScores(Scores):
    precision: float
    recall: float
    f1: float
    iou: float
    cd_l1: float
    hd: float


def cells_and_positions(x: np.ndarray, res: int, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(cells int64 [N,3], positions float64 [N,3]) from float positions or int cell indices.

    Integer input is taken as cell indices (positions = cell centres); float input as
    positions in [-0.5, 0.5]^3 (cells = their voxels). Anything outside is an error, not a
    silent clamp onto the border cell.
    """
    a = np.asarray(x)
    if a.size and np.issubdtype(a.dtype, np.integer):
        if a.ndim != 2 or a.shape[1] != 3:
            raise ValueError(f"{name} cells must be [N,3], got shape {a.shape}")
        if a.min() < 0 or a.max() >= res:
            raise ValueError(f"{name} cell index outside [0, {res})")
        cells = a.astype(np.int64)
        return cells, cell_centers(cells, res)
    p = as_points(a, name)
    if len(p) and np.abs(p).max() > 0.5 + _CUBE_TOL:
        raise ValueError(f"{name} has vertices outside [-0.5, 0.5]^3 (max |x| = {np.abs(p).max()})")
    return voxelize(p, res), p


def vertex_metrics(pred: np.ndarray, gt: np.ndarray, res: int) -> VertexScores:
    """Fine-cell P/R/F1/IoU plus vertex CD-L1 and HD between predicted and true vertices."""
    if isinstance(res, bool) or not isinstance(res, (int, np.integer)) or res <= 0:
        raise ValueError(f"res must be a positive int, got {res!r}")
    cp, pp = cells_and_positions(pred, int(res), "pred")
    cg, pg = cells_and_positions(gt, int(res), "gt")
    s = set_prf(cp, cg, canonical=False)
    if len(pp) and len(pg):
        nn = NearestPairs.between(pp, pg)
        cd, hd = nn.cd_l1, nn.hd
    else:
        cd = hd = 0.0 if len(pp) == len(pg) else float("inf")
    return VertexScores(s.precision, s.recall, s.f1, s.iou, cd, hd)
