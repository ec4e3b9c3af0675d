"""Undirected graph as CSR with sorted neighbour lists: the one structure every face-recovery
step indexes into, so that "is (a, b) an edge?" is a vectorised binary search, not a dict."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lato2.topology.edges import check_edges


@dataclass(frozen=True)
class Graph:
    """Edges ``[E,2]`` (i<j, unique, sorted) and their directed CSR ``slots``.

    Slot ``s`` is the directed edge ``src[s] -> nbr[s]``; slots are sorted by (src, nbr), so
    ``indptr[v]:indptr[v+1]`` lists v's neighbours in increasing order.
    """

    num_vertices: int
    edges: np.ndarray  # [E,2] int64
    prob: np.ndarray  # [E] float64 edge probability (1 where none was given)
    indptr: np.ndarray  # [V+1] int64
    src: np.ndarray  # [2E] int64
    nbr: np.ndarray  # [2E] int64
    slot_edge: np.ndarray  # [2E] int64 undirected edge id of each slot
    keys: np.ndarray  # [2E] int64 src * V + nbr, sorted (binary-search index)

    @property
    def num_edges(self) -> int:
        return len(self.edges)

    @property
    def degree(self) -> np.ndarray:
        return np.diff(self.indptr)

    def slot(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """CSR slot of each directed pair ``a -> b``, or -1 where it is not an edge."""
        a = np.asarray(a, dtype=np.int64)
        b = np.asarray(b, dtype=np.int64)
        keys = self.keys
        q = a * self.num_vertices + b
        pos = np.searchsorted(keys, q)
        pos = np.minimum(pos, max(len(keys) - 1, 0))
        hit = (keys[pos] == q) if len(keys) else np.zeros(q.shape, bool)
        return np.where(hit, pos, -1)

    def has_edge(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return self.slot(a, b) >= 0

    def edge_id(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Undirected edge id of each pair, or -1."""
        s = self.slot(a, b)
        return np.where(s >= 0, self.slot_edge[np.maximum(s, 0)], -1)

    def star(self, verts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Slots of ``verts`` (grouped per vertex, in order) and their local CSR pointer."""
        deg = self.degree[verts]
        ptr = np.r_[0, np.cumsum(deg)].astype(np.int64)
        local = np.arange(ptr[-1]) - np.repeat(ptr[:-1], deg)
        return np.repeat(self.indptr[:-1][verts], deg) + local, ptr

    def subgraph(self, keep: np.ndarray) -> Graph:
        """The graph on the same vertices with only the edges where ``keep`` is true."""
        return build_graph(self.num_vertices, self.edges[keep], self.prob[keep])


def build_graph(num_vertices: int, edges: np.ndarray, prob: np.ndarray | None = None) -> Graph:
    """Validate and canonicalise an edge list (either orientation, duplicates merged by max prob).

    Raises ``ValueError`` on a wrong shape, an out-of-range index, a self-loop, or a probability
    outside [0, 1]: a face set built from such input would be silently wrong.
    """
    e = check_edges(edges, num_vertices)
    if prob is None:
        p = np.ones(len(e))
    else:
        p = np.asarray(prob, dtype=np.float64).reshape(-1)
        if p.shape != (len(e),):
            raise ValueError(f"edge_prob must have shape [{len(e)}], got {np.shape(prob)}")
        if not np.isfinite(p).all() or (p < 0).any() or (p > 1).any():
            raise ValueError("edge_prob must be finite and within [0, 1]")
    e = np.sort(e, axis=1)
    key = e[:, 0] * num_vertices + e[:, 1]
    order = np.lexsort((-p, key))  # per key, highest probability first
    key, e, p = key[order], e[order], p[order]
    first = np.ones(len(key), bool)
    first[1:] = key[1:] != key[:-1]
    e, p = e[first], p[first]
    ne = len(e)
    src = np.concatenate([e[:, 0], e[:, 1]])
    dst = np.concatenate([e[:, 1], e[:, 0]])
    eid = np.concatenate([np.arange(ne), np.arange(ne)])
    order = np.lexsort((dst, src))
    src, dst, eid = src[order], dst[order], eid[order]
    indptr = np.zeros(num_vertices + 1, np.int64)
    np.cumsum(np.bincount(src, minlength=num_vertices), out=indptr[1:])
    return Graph(num_vertices, e, p, indptr, src, dst, eid, src * num_vertices + dst)
