"""torch Dataset over a sample store, and a collate that concatenates variable-size meshes.

``collate`` follows the flat-batch convention of sparse models: every array is concatenated
along its first axis and ``<key>_batch`` (int64) says which batch element each row came from.
Vertex-index arrays (``edges``, ``faces_tri``, ``faces_poly_index``) are shifted by the number
of vertices of the preceding elements, so they index the concatenated ``vertices``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from lato2.data.record import ARRAYS, VERTEX_INDEX_ARRAYS
from lato2.data.store import SampleStore, open_store


class MeshDataset(Dataset):
    """Meshes of one ``split`` (None: all) as dicts of tensors (``id``/``split`` stay str).

    ``keys`` selects the arrays read (default all); ``num_points`` subsamples the points,
    deterministically for a given ``seed`` (set a new seed per epoch for fresh subsets).
    """

    def __init__(
        self,
        store: SampleStore | str | Path,
        split: str | None = None,
        keys: Iterable[str] | None = None,
        num_points: int | None = None,
        seed: int = 0,
    ) -> None:
        self.store = store if isinstance(store, SampleStore) else open_store(store)
        self.index = self.store.indices(split)
        self.keys = list(ARRAYS) if keys is None else list(keys)
        self.num_points = num_points
        self.seed = seed

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, j: int) -> dict[str, Any]:
        return as_tensors(self.store.get(int(self.index[j]), self.num_points, self.keys, self.seed))


def as_tensors(item: dict[str, Any]) -> dict[str, Any]:
    """A `SampleStore.get` item with its arrays as tensors (what `collate` takes)."""
    return {k: torch.from_numpy(np.asarray(v)) if k in ARRAYS else v for k, v in item.items()}


def collate(batch: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Concatenate a list of ``MeshDataset`` items (see the module docstring).

    Output: ``id``/``split`` lists, ``num_vertices`` [B], each array concatenated, and
    ``<key>_batch`` [rows] for each array.
    """
    if not batch:
        raise ValueError("cannot collate an empty batch")
    nv = torch.as_tensor([int(b["num_vertices"]) for b in batch], dtype=torch.int64)
    shift = torch.cumsum(nv, 0) - nv
    out: dict[str, Any] = {
        "id": [b["id"] for b in batch],
        "split": [b["split"] for b in batch],
        "num_vertices": nv,
    }
    for key in (k for k in batch[0] if k in ARRAYS):
        parts = [torch.as_tensor(b[key]) for b in batch]
        if key in VERTEX_INDEX_ARRAYS:
            parts = [p.to(torch.int64) + s for p, s in zip(parts, shift.tolist(), strict=True)]
        sizes = torch.as_tensor([len(p) for p in parts], dtype=torch.int64)
        out[key] = torch.cat(parts)
        out[f"{key}_batch"] = torch.repeat_interleave(torch.arange(len(batch)), sizes)
    return out
