"""The V-Flow's per-cell regressor reference: a ridge map from each cell's condition points
to its latent, fitted on the train split, with no flow and no noise.

Why: the flow's condition gap says whether the flow reads its condition; this says how much
of the latent the condition can predict at all. If the regressor's latent decodes closer to
the true vertices than the flow's samples, the flow fails to learn what its condition holds;
if it decodes no closer than the train-mean latent, the latent is not a function of the
surface (a hash of where the vertices sit in their cells), and no flow can predict it
either. The map is linear on purpose: a fixed, cheap reference that training cannot
overfit, scored as the flow's samples are (`lato2.vflow.evaluate`).

Features of a cell of S (`cell_features`), from the condition points inside it, in cell
units (offsets ``(p - centre) * res`` in [-0.5, 0.5]): a bias, "no point here" (S is
dilated), log(1 + count), the mean offset and normal, and the offsets' and normals' second
moments; then the same averaged over the cell's 3x3x3 neighbourhood in S, so that a cell sees
the surface's local shape around it. The target is the latent normalised with the train
statistics (each channel weighed alike).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from lato2.data.cells import cell_keys
from lato2.grid import cell_centers, voxelize

# the upper triangle of a 3x3 second-moment matrix
_ROW, _COL = np.triu_indices(3)
OWN_FEATURES = 21  # 1 + 1 + 1 + 3 + 3 + 6 + 6


def cell_features(
    cells: np.ndarray, points: np.ndarray, normals: np.ndarray, res: int
) -> np.ndarray:
    """``[C, 2 * OWN_FEATURES]`` float64 features of ``cells [C,3]`` (module docstring) from
    the condition ``points [P,3]`` and ``normals [P,3]``; points outside ``cells`` are
    ignored."""
    cells = np.asarray(cells, np.int64).reshape(-1, 3)
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    nrm = np.asarray(normals, np.float64).reshape(-1, 3)
    find = _cell_rows(cells, res)
    ij = voxelize(pts, res).astype(np.int64)
    hit = find(ij)
    inside = hit >= 0
    row = hit[inside]
    u = (pts[inside] - cell_centers(ij[inside], res)) * res
    n = nrm[inside]
    per_point = np.concatenate(
        [u, n, u[:, _ROW] * u[:, _COL], n[:, _ROW] * n[:, _COL]],
        axis=1,
    )
    count = np.bincount(row, minlength=len(cells)).astype(np.float64)
    sums = np.zeros((len(cells), per_point.shape[1]))
    np.add.at(sums, row, per_point)
    means = sums / np.maximum(count, 1)[:, None]
    own = np.concatenate(
        [np.ones((len(cells), 1)), (count == 0)[:, None], np.log1p(count)[:, None], means], axis=1
    )
    return np.concatenate([own, _neighbourhood_mean(cells, find, own, res)], axis=1)


def _cell_rows(cells: np.ndarray, res: int):  # -> Callable[[np.ndarray], np.ndarray]
    """A lookup ``ij [M,3] -> [M]``: the row of each cell in ``cells`` (-1 when absent),
    by binary search in the sorted cell keys (sorted once)."""
    keys = cell_keys(cells, res)
    order = np.argsort(keys)
    sorted_keys = keys[order]

    def find(ij: np.ndarray) -> np.ndarray:
        q = cell_keys(ij, res)
        pos = np.minimum(np.searchsorted(sorted_keys, q), max(len(keys) - 1, 0))
        return np.where(sorted_keys[pos] == q, order[pos], -1)

    return find


def _neighbourhood_mean(cells: np.ndarray, find, own: np.ndarray, res: int) -> np.ndarray:  # noqa: ANN001
    """Each cell's mean of ``own`` over the cells of S in its 3x3x3 box (itself included),
    ``find`` being `_cell_rows` of ``cells``."""
    total = np.zeros_like(own)
    seen = np.zeros(len(cells))
    for d in np.stack(np.meshgrid(*[np.arange(-1, 2)] * 3, indexing="ij"), -1).reshape(-1, 3):
        nb = cells + d
        valid = ((nb >= 0) & (nb < res)).all(1)
        row = find(np.clip(nb, 0, res - 1))
        hit = valid & (row >= 0)
        total[hit] += own[row[hit]]
        seen[hit] += 1
    return total / np.maximum(seen, 1)[:, None]


@dataclass(frozen=True)
class CellRegressor:
    """``weights [F, ch]``: normalised latent = `cell_features` @ weights."""

    weights: np.ndarray
    res: int

    def predict(self, cells: np.ndarray, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """``[C, ch]`` float32 normalised latent on ``cells``."""
        return (cell_features(cells, points, normals, self.res) @ self.weights).astype(np.float32)


def fit_regressor(
    meshes: Iterable[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    res: int,
    ridge: float = 1e-3,
) -> CellRegressor:
    """Least squares with a ridge of ``ridge`` x the mean feature energy, over every cell of
    ``meshes``: ``(cells [C,3], normalised latent [C,ch], points [P,3], normals [P,3])``."""
    gram, cross, rows = None, None, 0
    for cells, z, pts, nrm in meshes:
        x = cell_features(cells, pts, nrm, res)
        y = np.asarray(z, np.float64)
        gram = x.T @ x if gram is None else gram + x.T @ x
        cross = x.T @ y if cross is None else cross + x.T @ y
        rows += len(x)
    if gram is None or rows == 0:
        raise ValueError("fit_regressor needs at least one mesh with cells")
    lam = ridge * np.trace(gram) / len(gram)
    weights = np.linalg.solve(gram + lam * np.eye(len(gram)), cross)
    return CellRegressor(weights, res)
