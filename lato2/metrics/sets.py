"""Set scores over integer rows (voxels, edges, polygons) and the canonical polygon form.

Predicted topology is compared with the ground truth as *sets*: an edge is the same edge
whichever way round it is written, and a polygon is the same polygon whatever corner it starts
at and whichever way it winds. ``canonical_polygon`` fixes one spelling per polygon so that
``lato2.topology`` and the metrics agree on what "the same face" means.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from lato2.metrics.scores import Scores


@dataclass(frozen=True)
class SetScores(Scores):
    """Precision/recall/F1/IoU of a predicted set against a ground-truth set.

    Conventions: both sets empty -> every score is 1 (nothing to find, nothing wrong);
    exactly one empty -> every score is 0.
    """

    precision: float
    recall: float
    f1: float
    iou: float
    tp: int
    num_pred: int
    num_gt: int


def scores_from_counts(tp: int, num_pred: int, num_gt: int) -> SetScores:
    """P = tp/|pred|, R = tp/|gt|, F1 = 2tp/(|pred|+|gt|), IoU = tp/|pred ∪ gt|."""
    if not 0 <= tp <= min(num_pred, num_gt):
        raise ValueError(f"tp={tp} impossible for |pred|={num_pred}, |gt|={num_gt}")
    if num_pred == 0 and num_gt == 0:
        return SetScores(1.0, 1.0, 1.0, 1.0, 0, 0, 0)
    if num_pred == 0 or num_gt == 0:
        return SetScores(0.0, 0.0, 0.0, 0.0, 0, num_pred, num_gt)
    return SetScores(
        precision=tp / num_pred,
        recall=tp / num_gt,
        f1=2.0 * tp / (num_pred + num_gt),
        iou=tp / (num_pred + num_gt - tp),
        tp=tp,
        num_pred=num_pred,
        num_gt=num_gt,
    )


def _as_rows(x: np.ndarray | Sequence[Sequence[int]], name: str, k: int | None) -> np.ndarray:
    try:
        a = np.asarray(x)
    except ValueError:
        raise ValueError(
            f"{name} rows differ in length; use polygon_prf for mixed-size faces"
        ) from None
    if a.size == 0:
        return np.zeros((0, k or 0), np.int64)
    if a.ndim != 2:
        raise ValueError(f"{name} must be a 2-D [N,k] array, got shape {a.shape}")
    if not np.issubdtype(a.dtype, np.integer):
        raise ValueError(f"{name} must hold integers, got dtype {a.dtype}")
    return a.astype(np.int64, copy=False)


def _check_simple(rows: np.ndarray, name: str) -> None:
    """A row that repeats an index has no unique canonical form; refuse it loudly."""
    if rows.shape[1] < 2 or not len(rows):
        return
    s = np.sort(rows, axis=1)
    bad = np.flatnonzero((s[:, 1:] == s[:, :-1]).any(axis=1))
    if bad.size:
        raise ValueError(f"{name} row {int(bad[0])} repeats an index: {rows[bad[0]].tolist()}")


def canonical_polygons(polys: np.ndarray) -> np.ndarray:
    """Canonical form of each row of an int array [N,k] (k >= 3) of distinct vertex indices.

    Rotate so the smallest index comes first, then of the two winding directions keep the one
    whose second element is smaller. Invariant under rotation and reflection of the cycle.
    """
    p = _as_rows(polys, "polygons", None)
    if not len(p):
        return p
    if p.shape[1] < 3:
        raise ValueError(f"a polygon needs at least 3 corners, got rows of {p.shape[1]}")
    _check_simple(p, "polygons")
    k = p.shape[1]
    shift = np.argmin(p, axis=1)[:, None]
    rot = np.take_along_axis(p, (shift + np.arange(k)) % k, axis=1)
    flip = rot[:, 1] > rot[:, -1]
    rot[flip, 1:] = rot[flip, :0:-1]
    return rot


def canonical_polygon(poly: Sequence[int] | np.ndarray) -> tuple[int, ...]:
    """Hashable canonical form of one polygon (see ``canonical_polygons``)."""
    row = np.asarray(poly, dtype=np.int64).reshape(1, -1)
    return tuple(int(i) for i in canonical_polygons(row)[0])


def canonical_edges(edges: np.ndarray) -> np.ndarray:
    """Each undirected edge as (min, max); self-loops are rejected."""
    e = _as_rows(edges, "edges", 2)
    if e.shape[1] != 2:
        raise ValueError(f"edges must be [N,2], got [N,{e.shape[1]}]")
    _check_simple(e, "edges")
    return np.sort(e, axis=1)


def count_common_rows(a: np.ndarray, b: np.ndarray) -> int:
    """|unique rows of a ∩ unique rows of b| for int arrays of equal width."""
    if not len(a) or not len(b):
        return 0
    ua, ub = np.unique(a, axis=0), np.unique(b, axis=0)
    _, counts = np.unique(np.concatenate([ua, ub]), axis=0, return_counts=True)
    return int((counts == 2).sum())


def set_prf(
    pred: np.ndarray | Sequence[Sequence[int]],
    gt: np.ndarray | Sequence[Sequence[int]],
    canonical: bool = True,
) -> SetScores:
    """Scores of the set of rows of ``pred`` [N,k] against the set of rows of ``gt`` [M,k].

    Duplicate rows count once (set semantics). With ``canonical``: k == 2 rows are undirected
    edges (sorted within the row); k >= 3 rows are polygons (``canonical_polygons``); k == 1 is
    used as is. Without it rows are compared verbatim (e.g. voxel coordinates).
    """
    p, g = _as_rows(pred, "pred", None), _as_rows(gt, "gt", None)
    if len(p) and len(g) and p.shape[1] != g.shape[1]:
        raise ValueError(f"pred rows have {p.shape[1]} columns but gt rows have {g.shape[1]}")
    if canonical:
        width = p.shape[1] if len(p) else g.shape[1]
        if width == 2:
            p, g = canonical_edges(p), canonical_edges(g)
        elif width >= 3:
            p, g = canonical_polygons(p), canonical_polygons(g)
    n_pred = len(np.unique(p, axis=0)) if len(p) else 0
    n_gt = len(np.unique(g, axis=0)) if len(g) else 0
    return scores_from_counts(count_common_rows(p, g), n_pred, n_gt)


def _canonical_set(polys: Iterable[Sequence[int]], name: str) -> set[tuple[int, ...]]:
    """Group polygons by size so each group is canonicalised in one vectorised call."""
    by_size: dict[int, list[np.ndarray]] = {}
    for i, poly in enumerate(polys):
        row = np.asarray(poly)
        if row.ndim != 1 or not np.issubdtype(row.dtype, np.integer):
            raise ValueError(f"{name}[{i}] is not a 1-D integer polygon: {poly!r}")
        by_size.setdefault(row.size, []).append(row)
    out: set[tuple[int, ...]] = set()
    for rows in by_size.values():
        out.update(map(tuple, canonical_polygons(np.stack(rows)).tolist()))
    return out


def polygon_prf(
    pred_polys: Iterable[Sequence[int]], gt_polys: Iterable[Sequence[int]]
) -> SetScores:
    """Polygon-level face scores for mixed-size faces (triangles, quads, n-gons).

    A predicted face matches only a ground-truth face with the same corners in the same cyclic
    order (either winding); a quad never matches its two triangles.
    """
    p, g = _canonical_set(pred_polys, "pred_polys"), _canonical_set(gt_polys, "gt_polys")
    return scores_from_counts(len(p & g), len(p), len(g))
