"""Reader of the latent cache (layout in ``latents_write``): a sequence of mesh dicts in id
order, plus the train-split statistics the flows normalise with.

Like ``SampleStore``, shard groups open lazily and re-open after a fork, so one store can be
handed to DataLoader workers. Opening checks the whole folder up front (tables, stats, every
shard): a half-written or foreign folder fails with one line naming it, not later in a worker.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any, Literal

import numpy as np
import zarr

from lato2.data.latent_stats import ArrayLike, denormalize, normalize
from lato2.data.latents_write import ARRAYS, FORMAT, write_latents
from lato2.data.sharded import ShardedStore
from lato2.data.split import SPLITS
from lato2.utils.atomic import recover

LatentKind = Literal["vvae", "tvae"]
KINDS: tuple[str, ...] = ("vvae", "tvae")
STAT_KEYS: tuple[str, ...] = ("vvae_mean", "vvae_std", "tvae_mean", "tvae_std")
INDEX_KEYS: tuple[str, ...] = ("attrs", "channels", "meshes", "num_shards")

__all__ = ["LatentKind", "LatentStore", "LatentStoreError", "open_latents", "write_latents"]


class LatentStoreError(ValueError):
    """The folder is not a (complete) latent store."""


def _load_json(path: Path, root: Path) -> dict[str, Any]:
    if not path.is_file():
        raise LatentStoreError(f"{root} is not a complete latent store: no {path.name}")
    try:
        obj = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise LatentStoreError(f"{path}: not valid JSON ({type(e).__name__})") from e
    if not isinstance(obj, dict):
        raise LatentStoreError(f"{path}: expected a JSON object")
    return obj


class _Shard:
    def __init__(self, path: Path) -> None:
        try:
            self.group = zarr.open_group(store=str(path), mode="r")
            table = self.group["offsets"][...]
            columns = self.group.attrs["offset_columns"]
            self.offsets = {a: table[:, columns.index(ARRAYS[a])] for a in ARRAYS}
            self.arrays = {a: self.group[a] for a in ARRAYS}
        except Exception as e:  # any zarr/codec failure means the shard is damaged
            raise LatentStoreError(f"{path}: unreadable latent shard ({type(e).__name__})") from e


class LatentStore(ShardedStore[_Shard]):
    """Meshes in id order. ``store[i]``: a dict with ``id``, ``split`` (str), ``num_vertices``,
    ``coords`` int32 [C, 3], ``feats`` float32 [C, ch] and ``tfeats`` float32 [V, d] (V = 0
    when the mesh has no T-VAE latent)."""

    def __init__(self, path: str | Path) -> None:
        self.path = recover(Path(path))
        if not self.path.is_dir():
            raise LatentStoreError(f"{self.path} is not a latent store (no such folder)")
        index = _load_json(self.path / "index.json", self.path)
        if index.get("format") != FORMAT:
            raise LatentStoreError(
                f"{self.path / 'index.json'}: format {index.get('format')!r}, expected {FORMAT}"
            )
        missing = [k for k in INDEX_KEYS if k not in index]
        if missing:
            raise LatentStoreError(f"{self.path / 'index.json'}: missing {missing}")
        stats = _load_json(self.path / "stats.json", self.path)
        self.channels: dict[str, int] = index["channels"]
        self.attrs: dict[str, Any] = index["attrs"]
        self.stats: dict[str, Any] = self._check_stats(stats)
        for k in range(index["num_shards"]):
            if not (self.path / "shards" / f"{k:05d}" / "zarr.json").is_file():
                raise LatentStoreError(f"{self.path} is incomplete: shard {k:05d} is missing")
        self._set_index(index["meshes"], _Shard)

    def _check_stats(self, stats: dict[str, Any]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key in STAT_KEYS:
            kind = key.split("_")[0]
            value = np.asarray(stats.get(key, []), np.float64)
            if value.shape != (self.channels[kind],):
                raise LatentStoreError(
                    f"{self.path / 'stats.json'}: {key} has {value.size} values, expected "
                    f"{self.channels[kind]}"
                )
            out[key] = value
        for kind in KINDS:
            out[f"{kind}_count"] = int(stats.get(f"{kind}_count", 0))
        return out

    def entry(self, i: int) -> dict[str, Any]:
        """Mesh ``i``'s row of index.json (counts, ``has_vvae``/``has_tvae``), no shard read."""
        return dict(self._entries[i])

    def indices(self, split: str | None = None, require: Iterable[LatentKind] = ()) -> np.ndarray:
        """Positions of the meshes of ``split`` (None: all) that have every latent of
        ``require`` (e.g. ``("tvae",)`` for the T-Flow, which cannot use a mesh without one)."""
        if split is not None and split not in SPLITS:
            raise ValueError(f"unknown split {split!r}; expected one of {SPLITS}")
        need = list(require)
        unknown = set(need) - set(KINDS)
        if unknown:
            raise ValueError(f"unknown latent kind(s) {sorted(unknown)}; expected {KINDS}")
        keep = [
            i
            for i, e in enumerate(self._entries)
            if (split is None or e["split"] == split) and all(e[f"has_{k}"] for k in need)
        ]
        return np.array(keep, dtype=np.int64)

    def get(self, i: int, keys: Iterable[str] | None = None) -> dict[str, Any]:
        """Mesh ``i``; ``keys`` restricts the arrays read (of coords, feats, tfeats)."""
        i, names, shard, j, out = self._locate(i, keys, ARRAYS, "latent store", "latent")
        out["num_vertices"] = np.int64(self._entries[i]["num_vertices"])
        for name in names:
            off = shard.offsets[name]
            out[name] = shard.arrays[name][int(off[j]) : int(off[j + 1])]
        return out

    def normalize(self, x: ArrayLike, kind: LatentKind) -> ArrayLike:
        """``(x - mean) / std`` with the train statistics of ``kind`` ('vvae': feats, 'tvae':
        tfeats); numpy or torch, in ``x``'s dtype."""
        return normalize(x, *self._moments(kind))

    def denormalize(self, x: ArrayLike, kind: LatentKind) -> ArrayLike:
        """The inverse of ``normalize``: a flow's sample back in the VAE's latent scale."""
        return denormalize(x, *self._moments(kind))

    def _moments(self, kind: str) -> tuple[np.ndarray, np.ndarray]:
        if kind not in KINDS:
            raise ValueError(f"unknown latent kind {kind!r}; expected one of {KINDS}")
        return self.stats[f"{kind}_mean"], self.stats[f"{kind}_std"]


def open_latents(path: str | Path) -> LatentStore:
    """Open the latent store written by ``write_latents`` (the ``cache-latents`` stage)."""
    return LatentStore(path)
