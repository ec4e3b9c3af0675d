"""Reader of a sample store (see ``store_write`` for the layout): a sequence of mesh dicts.

Shard groups are opened lazily and re-opened after a fork (zarr keeps an event-loop thread),
so one ``SampleStore`` can be handed to DataLoader workers.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import zarr

from lato2.data.record import ARRAYS
from lato2.data.sharded import ShardedStore
from lato2.data.split import SPLITS
from lato2.data.store_index import FORMAT
from lato2.utils.seeding import rng_for

POINT_KEYS: tuple[str, ...] = ("points", "normals", "vdf", "mode")


class _Shard:
    def __init__(self, path: Path) -> None:
        self.group = zarr.open_group(store=str(path), mode="r")
        table = self.group["offsets"][...]
        columns = self.group.attrs["offset_columns"]
        self.offsets = {n: table[:, columns.index(n)] for n in ARRAYS}
        self.arrays = {n: self.group[n] for n in ARRAYS}


class SampleStore(ShardedStore[_Shard]):
    """Meshes in id order. ``store[i]`` is ``store.get(i)``: a dict with ``id``, ``split``
    (str), ``num_vertices`` and every array of ``record.ARRAYS``."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        index_file = self.path / "index.json"
        if not index_file.is_file():
            raise FileNotFoundError(f"{self.path} is not a sample store (no index.json)")
        index = json.loads(index_file.read_text())
        if index.get("format") != FORMAT:
            raise ValueError(f"{index_file}: format {index.get('format')!r}, expected {FORMAT}")
        self.params: dict[str, Any] = index["params"]
        self._set_index(index["meshes"], _Shard)

    def indices(self, split: str | None = None) -> np.ndarray:
        """Positions of the meshes of ``split`` ('train', 'val', 'test'; None: all)."""
        if split is None:
            return np.arange(len(self), dtype=np.int64)
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}; expected one of {SPLITS}")
        return np.array(
            [i for i, e in enumerate(self._entries) if e["split"] == split], dtype=np.int64
        )

    def split_indices(self, split: str | None) -> list[int]:
        """`indices` as a list, and an error when the split is empty: every stage that reports
        metrics on a split must have meshes to report on."""
        idx = self.indices(split).tolist()
        if not idx:
            raise ValueError(f"{self.path} has no meshes in split {split or 'all'!r}")
        return idx

    def get(
        self,
        i: int,
        num_points: int | None = None,
        keys: Iterable[str] | None = None,
        seed: int = 0,
    ) -> dict[str, Any]:
        """Mesh ``i``; ``num_points`` keeps a random subset of the points (same ``seed``,
        same subset, in stored order); ``keys`` restricts the arrays read."""
        i, names, shard, j, out = self._locate(i, keys, ARRAYS, "store", "store")
        vo = shard.offsets["vertices"]
        out["num_vertices"] = np.int64(vo[j + 1] - vo[j])
        pick = None
        if num_points is not None:
            po = shard.offsets["points"]
            total = int(po[j + 1] - po[j])
            if not 0 < num_points <= total:
                raise ValueError(f"num_points must be in [1, {total}], got {num_points}")
            rng = rng_for(seed, "subsample", self.ids[i], num_points)
            pick = np.sort(rng.choice(total, size=num_points, replace=False))
        for name in names:
            off = shard.offsets[name]
            rows = shard.arrays[name][int(off[j]) : int(off[j + 1])]
            out[name] = rows[pick] if pick is not None and name in POINT_KEYS else rows
        return out


def open_store(path: str | Path) -> SampleStore:
    """Open the sample store written by ``lato2 sample`` (or ``sample-merge``)."""
    return SampleStore(path)
