"""Score candidate cycles and keep a consistent subset of them as faces.

A cycle scores by the fraction of its corners that are wedges of the rotation system, then
by how probable its edges are, then by how planar it is. Selection is greedy in that order
under two constraints that hold on every edge-manifold mesh: an edge bounds at most two faces,
and a corner wedge (v; a, b) belongs to at most one face. Uncontested candidates of a tier
are accepted in one vectorised step; only the contested few go through a Python loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lato2.topology.graph import Graph
from lato2.topology.rotation import Rotation, is_wedge


@dataclass(frozen=True)
class Candidates:
    """Cycles of mixed size, flat: ``verts[offsets[i]:offsets[i+1]]`` is cycle i in order."""

    verts: np.ndarray  # [sum k] int64
    offsets: np.ndarray  # [N+1] int64

    @property
    def size(self) -> np.ndarray:
        return np.diff(self.offsets)

    def __len__(self) -> int:
        return len(self.offsets) - 1

    @classmethod
    def from_blocks(cls, blocks: list[np.ndarray]) -> Candidates:
        """Concatenate ``[N_k, k]`` arrays of cycles of fixed size k."""
        blocks = [b for b in blocks if len(b)]
        if not blocks:
            return cls(np.zeros(0, np.int64), np.zeros(1, np.int64))
        verts = np.concatenate([b.reshape(-1) for b in blocks]).astype(np.int64)
        sizes = np.concatenate([np.full(len(b), b.shape[1]) for b in blocks])
        return cls(verts, np.r_[0, np.cumsum(sizes)].astype(np.int64))

    @classmethod
    def concat(cls, parts: list[Candidates]) -> Candidates:
        verts = np.concatenate([p.verts for p in parts])
        sizes = np.concatenate([p.size for p in parts])
        return cls(verts.astype(np.int64), np.r_[0, np.cumsum(sizes)].astype(np.int64))

    def neighbours(self) -> tuple[np.ndarray, np.ndarray]:
        """(previous, next) vertex of every corner, cyclically within its cycle."""
        n = len(self.verts)
        idx = np.arange(n)
        start = np.repeat(self.offsets[:-1], self.size)
        end = np.repeat(self.offsets[1:], self.size)
        nxt = np.where(idx + 1 < end, idx + 1, start)
        prv = np.where(idx > start, idx - 1, end - 1)
        return self.verts[prv], self.verts[nxt]

    def subset(self, keep: np.ndarray) -> Candidates:
        """The cycles ``keep`` (indices), in that order."""
        keep = np.asarray(keep, dtype=np.int64)
        size = self.size[keep]
        start = np.repeat(self.offsets[:-1][keep], size)
        local = np.arange(int(size.sum())) - np.repeat(np.cumsum(size) - size, size)
        return Candidates(self.verts[start + local], np.r_[0, np.cumsum(size)].astype(np.int64))

    def polygons(self) -> list[list[int]]:
        """Plain lists, in order (grouped by size internally, so no per-face numpy split)."""
        out: list[list[int]] = [[] for _ in range(len(self))]
        size = self.size
        for k in np.unique(size):
            ids = np.flatnonzero(size == k)
            rows = self.verts[self.offsets[ids][:, None] + np.arange(k)].tolist()
            for i, row in zip(ids.tolist(), rows, strict=True):
                out[i] = row
        return out


@dataclass(frozen=True)
class Scored:
    cands: Candidates
    wedge_frac: np.ndarray  # [N]
    score: np.ndarray  # [N] higher is better
    edge_ids: np.ndarray  # [sum k] edge (corner -> next) of the full graph
    corner_keys: np.ndarray  # [C] sorted unique corner wedge keys
    corner_ids: np.ndarray  # [sum k] index of each corner's wedge in ``corner_keys``


def nonplanarity(x: np.ndarray, c: Candidates) -> np.ndarray:
    """RMS distance of the corners to their least-squares plane over the RMS edge length
    (zero for triangles, which are computed no further)."""
    out = np.zeros(len(c))
    big = np.flatnonzero(c.size > 3)
    if len(big):
        out[big] = _nonplanarity(x, c.subset(big) if len(big) < len(c) else c)
    return out


def _nonplanarity(x: np.ndarray, c: Candidates) -> np.ndarray:
    n = len(c)
    fid = np.repeat(np.arange(n), c.size)
    p = x[c.verts]
    centre = np.stack([np.bincount(fid, p[:, k], n) for k in range(3)], 1) / c.size[:, None]
    d = p - centre[fid]
    cov = np.zeros((n, 3, 3))
    np.add.at(cov, fid, d[:, :, None] * d[:, None, :])
    w = np.linalg.eigvalsh(cov)
    _, nxt = c.neighbours()
    elen2 = np.bincount(fid, ((x[nxt] - p) ** 2).sum(1), n) / c.size
    return np.sqrt(np.maximum(w[:, 0], 0) / c.size / np.maximum(elen2, 1e-30))


def polygon_normals(x: np.ndarray, c: Candidates) -> np.ndarray:
    """[N,3] unit Newell normal of each cycle, by its winding (zero where degenerate)."""
    n = len(c)
    _, nxt = c.neighbours()
    cr = np.cross(x[c.verts], x[nxt])
    fid = np.repeat(np.arange(n), c.size)
    s = np.stack([np.bincount(fid, cr[:, k], n) for k in range(3)], 1)
    norm = np.linalg.norm(s, axis=1, keepdims=True)
    return s / np.where(norm > 0, norm, 1.0)


@dataclass(frozen=True)
class CornerSlots:
    """CSR slots of each corner's two edges (v -> previous, v -> next), in the full graph and
    in the strong graph (-1 where that edge is weak): rotation-independent, computed once."""

    a: np.ndarray
    b: np.ndarray
    strong_a: np.ndarray
    strong_b: np.ndarray
    corner_keys: np.ndarray  # [C] sorted unique corner wedge keys
    corner_ids: np.ndarray  # [sum k] index of each corner's wedge in ``corner_keys``


def corner_slots(g: Graph, strong: Graph, c: Candidates) -> CornerSlots:
    prv, nxt = c.neighbours()
    v = c.verts
    sa, sb = g.slot(v, prv), g.slot(v, nxt)
    if (sa < 0).any() or (sb < 0).any():
        raise ValueError("a candidate cycle uses a pair that is not an edge")
    ck, cid = np.unique(corner_key(g, sa, sb), return_inverse=True)
    if strong is g:
        return CornerSlots(sa, sb, sa, sb, ck, cid)
    return CornerSlots(sa, sb, strong.slot(v, prv), strong.slot(v, nxt), ck, cid)


def score(g: Graph, rot: Rotation, c: Candidates, slots: CornerSlots, base: np.ndarray) -> Scored:
    """4 x wedge fraction (in the strong graph's rotation) + ``base_score``."""
    wedge = is_wedge(rot, slots.strong_a, slots.strong_b)
    n = len(c)
    fid = np.repeat(np.arange(n), c.size)
    wedge_frac = np.bincount(fid, wedge, n) / np.maximum(c.size, 1)
    score = wedge_frac * 4.0 + base
    return Scored(c, wedge_frac, score, g.slot_edge[slots.b], slots.corner_keys, slots.corner_ids)


def base_score(x: np.ndarray, g: Graph, c: Candidates, slots: CornerSlots) -> np.ndarray:
    """2 x mean edge probability - min(non-planarity, 1): the rotation-free part of a score."""
    eids = g.slot_edge[slots.b]
    n = len(c)
    fid = np.repeat(np.arange(n), c.size)
    mean_p = np.bincount(fid, g.prob[eids], n) / np.maximum(c.size, 1)
    return mean_p * 2.0 - np.minimum(nonplanarity(x, c), 1.0)


def corner_key(g: Graph, slot_a: np.ndarray, slot_b: np.ndarray) -> np.ndarray:
    """Unique id of the corner wedge between two slots of one vertex (either order)."""
    lo, hi = np.minimum(slot_a, slot_b), np.maximum(slot_a, slot_b)
    return lo * (len(g.src) + 1) + hi


def usage(g: Graph, c: Candidates) -> tuple[np.ndarray, np.ndarray]:
    """How the faces ``c`` use ``g``: faces per edge ``[E]`` and their corner keys."""
    prv, nxt = c.neighbours()
    sa, sb = g.slot(c.verts, prv), g.slot(c.verts, nxt)
    ok = (sa >= 0) & (sb >= 0)
    edge_use = np.bincount(g.slot_edge[sb[ok]], minlength=g.num_edges)
    return edge_use, corner_key(g, sa[ok], sb[ok])


def select(
    sc: Scored,
    num_edges: int,
    lo: float,
    hi: float = np.inf,
    edge_use: np.ndarray | None = None,
    taken_corners: np.ndarray | None = None,
) -> np.ndarray:
    """Indices of the accepted candidates with wedge fraction in [lo, hi) (greedy by tier,
    then score; see module doc), given faces already taken (their ``usage``)."""
    c = sc.cands
    edge_use = np.zeros(num_edges, np.int64) if edge_use is None else edge_use.copy()
    ck, cinv = sc.corner_keys, sc.corner_ids
    corner_use = np.zeros(len(ck), np.int64)
    if taken_corners is not None and len(taken_corners) and len(ck):
        pos = np.minimum(np.searchsorted(ck, taken_corners), len(ck) - 1)
        np.add.at(corner_use, pos[ck[pos] == taken_corners], 1)
    fid = np.repeat(np.arange(len(c)), c.size)
    wf = sc.wedge_frac
    tiers = np.unique(wf[(wf >= lo - 1e-9) & (wf < hi - 1e-9)])[::-1]
    accepted: list[np.ndarray] = []
    for k, t in enumerate(tiers):
        top = hi if k == 0 else tiers[k - 1]
        tier = np.flatnonzero((wf >= t - 1e-9) & (wf < top - 1e-9))
        if not len(tier):
            continue
        tier = tier[np.argsort(-sc.score[tier], kind="stable")]
        in_tier = np.zeros(len(c), bool)
        in_tier[tier] = True
        m = in_tier[fid]
        e_t = edge_use + np.bincount(sc.edge_ids[m], minlength=num_edges)
        c_t = corner_use + np.bincount(cinv[m], minlength=len(ck))
        bad = (e_t[sc.edge_ids] > 2) | (c_t[cinv] > 1)
        bad_face = np.bincount(fid, bad, len(c)) > 0
        free = tier[~bad_face[tier]]
        accepted.append(free)
        mf = np.zeros(len(c), bool)
        mf[free] = True
        edge_use += np.bincount(sc.edge_ids[mf[fid]], minlength=num_edges)
        corner_use += np.bincount(cinv[mf[fid]], minlength=len(ck))
        contested = tier[bad_face[tier]]
        accepted.append(_greedy(contested, c.offsets, sc.edge_ids, cinv, edge_use, corner_use))
    return np.sort(np.concatenate(accepted)) if accepted else np.zeros(0, np.int64)


def _greedy(
    order: np.ndarray,
    offsets: np.ndarray,
    edge_ids: np.ndarray,
    cinv: np.ndarray,
    edge_use: np.ndarray,
    corner_use: np.ndarray,
) -> np.ndarray:
    """Sequential greedy over the contested candidates; updates the usage arrays in place."""
    out = []
    for f in order.tolist():
        a, b = offsets[f], offsets[f + 1]
        es, cs = edge_ids[a:b], cinv[a:b]
        if (edge_use[es] < 2).all() and (corner_use[cs] < 1).all():
            edge_use[es] += 1
            corner_use[cs] += 1
            out.append(f)
    return np.asarray(out, np.int64)
