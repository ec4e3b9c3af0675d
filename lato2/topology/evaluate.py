"""Face-recovery scores: polygon F1 overall and per face size (triangles, quads, n-gons)."""

from __future__ import annotations

from collections.abc import Sequence

from lato2.metrics.sets import SetScores, polygon_prf

SIZE_CLASSES = {"tri": (3, 3), "quad": (4, 4), "ngon": (5, 10**9)}


def face_scores(pred: Sequence[Sequence[int]], gt: Sequence[Sequence[int]]) -> dict[str, SetScores]:
    """``all`` plus one entry per size class; a class absent from both sets scores 1."""
    out = {"all": polygon_prf(pred, gt)}
    for name, (lo, hi) in SIZE_CLASSES.items():
        p = [f for f in pred if lo <= len(f) <= hi]
        g = [f for f in gt if lo <= len(f) <= hi]
        out[name] = polygon_prf(p, g)
    return out
