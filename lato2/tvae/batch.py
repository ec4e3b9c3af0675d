"""A padded batch of meshes for the T-VAE (variable vertex count per mesh).

Meshes are padded to the largest N; ``valid`` hides the padding from every attention
block (key padding) and from the KL, and edges/pairs carry their mesh index, so a batch
gives each mesh exactly what it would get alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import torch
from torch import Tensor

from lato2.topology.edges import canonical_edges
from lato2.tvae.candidates import sample_candidates


@dataclass(frozen=True)
class TopoBatch:
    coords: Tensor  # [B,N,3] float32 in [-0.5, 0.5]
    valid: Tensor  # [B,N] bool
    edges: Tensor  # [E,3] int64 rows (batch, i, j), i<j: seen by the encoder mask only
    pairs: Tensor | None = None  # [M,3] int64 candidate pairs (batch, i, j) for the loss
    labels: Tensor | None = None  # [M] float32, 1 for a true edge

    def __post_init__(self) -> None:
        b, n = self.valid.shape
        if self.coords.shape != (b, n, 3):
            raise ValueError(f"coords {tuple(self.coords.shape)} do not match valid {(b, n)}")
        for name in ("edges", "pairs"):
            t = getattr(self, name)
            if t is None:
                continue
            if t.dim() != 2 or t.shape[1] != 3 or t.dtype != torch.int64:
                raise ValueError(f"{name} must be int64 [*,3] rows (batch, i, j)")
            if t.numel() and (t[:, 0].min() < 0 or t[:, 0].max() >= b):
                raise ValueError(f"{name}: batch index out of range")
            if t.numel() and (t[:, 1:].min() < 0 or t[:, 1:].max() >= n):
                raise ValueError(f"{name}: vertex index out of range")
            if (
                t.numel()
                and not (self.valid[t[:, 0], t[:, 1]] & self.valid[t[:, 0], t[:, 2]]).all()
            ):
                raise ValueError(f"{name} touch padding vertices")
        if (self.pairs is None) != (self.labels is None):
            raise ValueError("pairs and labels come together")
        if self.labels is not None and self.labels.shape != (self.pairs.shape[0],):
            raise ValueError("labels must be [M], one per pair")

    @property
    def batch_size(self) -> int:
        return self.valid.shape[0]

    @property
    def num_vertices(self) -> int:
        return self.valid.shape[1]

    def to(self, device: torch.device | str) -> TopoBatch:
        moved = {
            k: (v.to(device) if isinstance(v, Tensor) else v) for k, v in self.__dict__.items()
        }
        return replace(self, **moved)


def _batched(rows: Sequence[np.ndarray | Tensor]) -> Tensor:
    parts = [
        torch.cat([torch.full((len(r), 1), b), torch.as_tensor(np.asarray(r)).reshape(-1, 2)], 1)
        for b, r in enumerate(rows)
    ]
    return torch.cat(parts).long() if parts else torch.zeros(0, 3, dtype=torch.long)


def collate_meshes(
    meshes: Sequence[tuple[np.ndarray, np.ndarray]],
    knn_k: int = 0,
    num_random_per_vertex: int = 0,
    generator: torch.Generator | None = None,
) -> TopoBatch:
    """Pad ``(vertices [N,3], edges [E,2])`` pairs into one batch.

    With a generator, training candidates are drawn per mesh (`sample_candidates`), in
    mesh order, so the batch is reproducible from the generator's state.
    """
    if not meshes:
        raise ValueError("cannot collate an empty list of meshes")
    n_max = max(len(v) for v, _ in meshes)
    coords = torch.zeros(len(meshes), n_max, 3)
    valid = torch.zeros(len(meshes), n_max, dtype=torch.bool)
    edges = []
    for b, (v, e) in enumerate(meshes):
        v = np.asarray(v, np.float64).reshape(-1, 3)
        coords[b, : len(v)] = torch.from_numpy(v).float()
        valid[b, : len(v)] = True
        edges.append(canonical_edges(e, len(v)))
    pairs = labels = None
    if generator is not None:
        cands = [
            sample_candidates(v, e, knn_k, num_random_per_vertex, generator)
            for (v, _), e in zip(meshes, edges, strict=True)
        ]
        pairs = _batched([c.pairs for c in cands])
        labels = torch.cat([c.labels for c in cands])
    return TopoBatch(coords, valid, _batched(edges), pairs, labels)
