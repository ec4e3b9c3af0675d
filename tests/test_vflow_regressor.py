"""The V-Flow's per-cell regressor reference: its features read only a cell's own points
(and its neighbours' in S), do not depend on the point order, and the ridge fit recovers a
linear map that exists."""

from __future__ import annotations

import numpy as np

from lato2.data.cells import point_cells
from lato2.grid import cell_centers
from lato2.vflow.regressor import OWN_FEATURES, cell_features, fit_regressor

RES = 8


def _cloud(seed: int, n: int = 400) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return 0.35 * d, d  # a sphere's points and their normals


def test_own_features_are_the_cells_point_statistics() -> None:
    pts, nrm = _cloud(0)
    cells = point_cells(pts, RES, dilation=1)
    f = cell_features(cells, pts, nrm, RES)
    assert f.shape == (len(cells), 2 * OWN_FEATURES)
    ij = np.floor((pts + 0.5) * RES).astype(int)
    c = int(np.flatnonzero((cells == ij[0]).all(1))[0])
    mine = (ij == cells[c]).all(1)
    u = (pts[mine] - cell_centers(cells[c][None], RES)) * RES
    assert f[c, 0] == 1 and f[c, 1] == 0 and np.isclose(f[c, 2], np.log1p(mine.sum()))
    assert np.allclose(f[c, 3:6], u.mean(0)) and np.allclose(f[c, 6:9], nrm[mine].mean(0))
    assert np.all(np.abs(f[:, 3:6]) <= 0.5 + 1e-9)  # offsets in cell units
    empty = ~np.isin(np.arange(len(cells)), np.unique(
        [int(np.flatnonzero((cells == q).all(1))[0]) for q in ij]))  # fmt: skip
    assert empty.any() and np.all(f[empty, 1] == 1) and np.all(f[empty, 3:OWN_FEATURES] == 0)


def test_features_ignore_point_order_and_points_outside_s() -> None:
    pts, nrm = _cloud(1)
    cells = point_cells(pts[:200], RES)
    f = cell_features(cells, pts[:200], nrm[:200], RES)
    perm = np.random.default_rng(2).permutation(200)
    assert np.allclose(cell_features(cells, pts[perm], nrm[perm], RES), f)
    far = np.array([[0.49, 0.49, 0.49]])  # a cell not in S
    assert not (np.floor((far + 0.5) * RES) == cells).all(1).any()
    more = cell_features(cells, np.r_[pts[:200], far], np.r_[nrm[:200], far], RES)
    assert np.allclose(more, f)


def test_ridge_fit_recovers_a_linear_map_and_generalises() -> None:
    w = np.random.default_rng(3).normal(size=(2 * OWN_FEATURES, 5))
    meshes = []
    for seed in range(6):
        pts, nrm = _cloud(seed)
        cells = point_cells(pts, RES, dilation=1)
        meshes.append((cells, cell_features(cells, pts, nrm, RES) @ w, pts, nrm))
    reg = fit_regressor(meshes[:5], RES, ridge=1e-9)
    cells, z, pts, nrm = meshes[5]
    pred = reg.predict(cells, pts, nrm)
    assert pred.shape == z.shape and pred.dtype == np.float32
    assert np.abs(pred - z).max() < 1e-3 * np.abs(z).max()
    # with noise targets there is nothing to find: held-out R2 about 0 or below
    noise = [(c, np.random.default_rng(9 + k).normal(size=(len(c), 5)), p, n)
             for k, (c, _, p, n) in enumerate(meshes)]  # fmt: skip
    reg = fit_regressor(noise[:5], RES)
    c, z, p, n = noise[5]
    r2 = 1 - ((reg.predict(c, p, n) - z) ** 2).sum() / ((z - z.mean(0)) ** 2).sum()
    assert r2 < 0.05
