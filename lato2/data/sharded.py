"""What the sample store and the latent store share: meshes in id order from an index, and
shard groups opened lazily and re-opened after a fork (zarr keeps an event-loop thread), so
one store object can be handed to DataLoader workers."""

from __future__ import annotations

import os
from collections.abc import Callable, Collection, Iterable, Sequence
from pathlib import Path
from typing import Any, Generic, TypeVar

S = TypeVar("S")


class ShardedStore(Sequence[dict[str, Any]], Generic[S]):
    """Base of `SampleStore` and `LatentStore`; ``store[i]`` is ``store.get(i)``."""

    path: Path

    def _set_index(
        self, meshes: dict[str, dict[str, Any]], open_shard: Callable[[Path], S]
    ) -> None:
        self.ids: list[str] = sorted(meshes)
        self._entries = [meshes[i] for i in self.ids]
        self._position = {mesh_id: i for i, mesh_id in enumerate(self.ids)}
        self._open_shard = open_shard
        self._shards: dict[int, S] = {}
        self._pid = os.getpid()

    def get(self, i: int, *args: Any, **kwargs: Any) -> dict[str, Any]:
        raise NotImplementedError

    def __len__(self) -> int:
        return len(self.ids)

    def __getitem__(self, i: int) -> dict[str, Any]:  # type: ignore[override]
        return self.get(i)

    def position(self, mesh_id: str) -> int:
        """Index of ``mesh_id`` in this sequence."""
        return self._position[mesh_id]

    def split(self, i: int) -> str:
        return self._entries[i]["split"]

    def _locate(
        self, i: int, keys: Iterable[str] | None, arrays: Collection[str], kind: str, noun: str
    ) -> tuple[int, list[str], S, int, dict[str, Any]]:
        """What every ``get`` starts with: mesh ``i`` (negative from the end), the arrays to
        read (``keys``, default all ``arrays``), its shard and row there, and the item's
        ``id`` and ``split``. Errors name the store (``kind``) and its arrays (``noun``)."""
        if not -len(self) <= i < len(self):
            raise IndexError(f"mesh {i} out of range for a {kind} of {len(self)}")
        i = i % len(self)
        names = list(arrays) if keys is None else list(keys)
        unknown = set(names) - set(arrays)
        if unknown:
            raise KeyError(f"unknown {noun} array(s) {sorted(unknown)}; have {list(arrays)}")
        entry = self._entries[i]
        shard, j = self._shard(entry["shard"]), entry["local"]
        return i, names, shard, j, {"id": self.ids[i], "split": entry["split"]}

    def _shard(self, k: int) -> S:
        if os.getpid() != self._pid:  # forked: zarr handles from the parent are not reusable
            self._shards, self._pid = {}, os.getpid()
        if k not in self._shards:
            self._shards[k] = self._open_shard(self.path / "shards" / f"{k:05d}")
        return self._shards[k]
