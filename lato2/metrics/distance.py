"""Nearest-neighbour distances between two point sets: the core of CD-L1, CD-L2 and HD.

Definitions (A, B finite point sets, d(x, S) = min over s in S of ||x - s||_2):
  CD-L1 = ( mean_{a in A} d(a, B)   + mean_{b in B} d(b, A)   ) / 2
  CD-L2 = ( mean_{a in A} d(a, B)^2 + mean_{b in B} d(b, A)^2 ) / 2
  HD    = max( max_{a in A} d(a, B), max_{b in B} d(b, A) )
Both directions are *averaged*, not summed (MeshAnythingV2 sums; its CD is twice ours).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


def as_points(x: np.ndarray, name: str) -> np.ndarray:
    """float64 [N,3] with finite entries, or a ValueError naming the argument."""
    a = np.asarray(x, dtype=np.float64)
    if a.size == 0:
        return np.zeros((0, 3), np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must be [N,3], got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} contains NaN or inf")
    return a


def nearest(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For every src point: (distance to its nearest dst point, index of that point)."""
    if not len(dst):
        raise ValueError("nearest neighbour in an empty point set is undefined")
    dist, idx = cKDTree(dst).query(src, k=1)
    return np.asarray(dist, np.float64), np.asarray(idx, np.int64)


@dataclass(frozen=True)
class NearestPairs:
    """Both directed nearest-neighbour matchings between A and B."""

    d_ab: np.ndarray  # [|A|] distance of each a to B
    i_ab: np.ndarray  # [|A|] index into B of that neighbour
    d_ba: np.ndarray  # [|B|]
    i_ba: np.ndarray  # [|B|] index into A

    @classmethod
    def between(cls, a: np.ndarray, b: np.ndarray) -> NearestPairs:
        a, b = as_points(a, "a"), as_points(b, "b")
        if not len(a) or not len(b):
            raise ValueError(f"both point sets must be non-empty (got {len(a)} and {len(b)})")
        d_ab, i_ab = nearest(a, b)
        d_ba, i_ba = nearest(b, a)
        return cls(d_ab, i_ab, d_ba, i_ba)

    @property
    def cd_l1(self) -> float:
        return 0.5 * (float(self.d_ab.mean()) + float(self.d_ba.mean()))

    @property
    def cd_l2(self) -> float:
        return 0.5 * (float(np.mean(self.d_ab**2)) + float(np.mean(self.d_ba**2)))

    @property
    def hd(self) -> float:
        return max(float(self.d_ab.max()), float(self.d_ba.max()))
