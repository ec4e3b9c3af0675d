"""Stage ``sample``: sample every ok mesh of the source folders into a sharded Zarr v3 store.

Layout of ``STORE/``:

- ``shards/<k:05d>/``: one Zarr v3 group per ``sample.meshes_per_shard`` input meshes (in id
  order). Each array of ``record.ARRAYS`` is concatenated over the group's meshes; the
  ``offsets`` table (int64 [M+1, A], column a for array ``attrs["offset_columns"][a]``) gives
  each mesh's rows: mesh j of array a is rows offsets[j, a]:offsets[j+1, a]. Group attributes
  also hold ``ids``, ``splits``, ``folders``, ``sources``, ``num_collisions`` (one per mesh).
  Arrays are written with the sharding codec (one file per array) around zstd chunks; point
  arrays are chunked one mesh per chunk, so reading a mesh touches one chunk.
- ``index.json`` (id -> shard, local index, split; the params used), ``manifest.csv`` (one
  row per input mesh, rejected ones with a reason), ``summary.json`` (dvc metrics: headline
  counts), ``report.json`` (rejection reasons, per-folder counts, statistics' totals/means).

Unsharded, the whole store is built in a temporary directory and renamed into place. With
``shard=(i, n)`` job i writes the shards k with k % n == i, each atomically, plus
``index.part-<i>.json``; ``merge_store`` then writes the tables.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import zarr
from zarr.codecs import ZstdCodec

from lato2.config import Params
from lato2.data.record import ARRAYS, MeshRecord, process_mesh
from lato2.data.sources import SourceMesh, list_sources
from lato2.data.store_index import COLUMNS, finalize, make_part, part_path
from lato2.utils.atomic import atomic_path, write_json
from lato2.utils.parallel import pmap
from lato2.utils.seeding import stable_hash

POINT_ARRAYS: tuple[str, ...] = ("points", "normals", "vdf", "mode")
MESH_CHUNK_ROWS = 16384  # rows per chunk for the per-mesh (vertex, edge, face) arrays


def recorded_params(params: Params) -> dict[str, Any]:
    """The params that determine the store's bytes (workers does not, so it is left out)."""
    return {
        "seed": params.seed,
        "sample": params.sample.model_dump(mode="json", exclude={"workers"}),
        "grid": params.grid.model_dump(mode="json"),
        "split": params.split.model_dump(mode="json"),
    }


def _write_array(group: zarr.Group, name: str, data: np.ndarray, rows: int, level: int) -> None:
    chunks = (max(1, min(rows, len(data))),) + data.shape[1:]
    shards = None
    if len(data):
        shards = (math.ceil(len(data) / chunks[0]) * chunks[0],) + data.shape[1:]
    arr = group.create_array(
        name,
        shape=data.shape,
        dtype=data.dtype,
        chunks=chunks,
        shards=shards,
        compressors=ZstdCodec(level=level),
    )
    if len(data):
        arr[...] = data


def write_shard(path: Path, records: Sequence[MeshRecord], params: Params) -> None:
    """One Zarr v3 group holding the ok ``records`` (in order)."""
    ok = [r for r in records if r.status == "ok"]
    group = zarr.open_group(store=str(path), mode="w", zarr_format=3)
    group.attrs.update(
        {
            "folders": [r.folder for r in ok],
            "ids": [r.id for r in ok],
            "num_collisions": [r.stats["num_collisions"] for r in ok],
            "offset_columns": list(ARRAYS),
            "sources": [r.source for r in ok],
            "splits": [r.split for r in ok],
        }
    )
    level = params.sample.zstd_level
    offsets = np.zeros((len(ok) + 1, len(ARRAYS)), np.int64)
    for a, (name, (dtype, row)) in enumerate(ARRAYS.items()):
        parts = [r.arrays[name] for r in ok]
        data = np.concatenate(parts) if parts else np.zeros((0, *row), dtype)
        offsets[1:, a] = np.cumsum([len(p) for p in parts])
        rows = params.sample.num_points if name in POINT_ARRAYS else MESH_CHUNK_ROWS
        _write_array(group, name, data.astype(dtype, copy=False), rows, level)
    _write_array(group, "offsets", offsets, MESH_CHUNK_ROWS, level)


def _rows(records: Sequence[MeshRecord], shard: int) -> list[dict[str, Any]]:
    rows, local = [], 0
    for r in records:
        row = dict.fromkeys(COLUMNS, "")
        row.update(id=r.id, status=r.status, reason=r.reason, split=r.split)
        row.update(folder=r.folder, source=r.source, **r.stats)
        if r.status == "ok":
            row.update(shard=shard, local=local)
            local += 1
        rows.append(row)
    return rows


def _sample_shards(
    shards: Sequence[Sequence[SourceMesh]], ks: Sequence[int], root: Path, params: Params
) -> list[dict[str, Any]]:
    """Process and write shards ``ks`` under ``root/shards``, each atomically."""
    fn = partial(process_mesh, params=params)
    rows: list[dict[str, Any]] = []
    for k in ks:
        records = pmap(fn, shards[k], params.sample.workers, desc=f"sample shard {k:05d}")
        with atomic_path(root / "shards" / f"{k:05d}") as tmp:
            write_shard(tmp, records, params)
        rows += _rows(records, k)
    return rows


def sample_folders(
    srcs: Sequence[str | Path],
    out: str | Path,
    params: Params,
    shard: tuple[int, int] | None = None,
) -> dict[str, Any] | None:
    """Sample the ok meshes of ``srcs`` into the store ``out``.

    Unsharded (``shard=None``) returns the report (``store_index.summarize``). With ``shard=(i, n)`` this job writes its
    shards and partial index only and returns None; run ``merge_store`` once all are done.
    """
    out = Path(out)
    items = list_sources(srcs)
    if not items:
        raise ValueError(f"no mesh with status ok in {[str(s) for s in srcs]}")
    per = params.sample.meshes_per_shard
    shards = [items[s : s + per] for s in range(0, len(items), per)]
    header = {
        "params": recorded_params(params),
        "num_shards": len(shards),
        "shard_count": 1 if shard is None else shard[1],
        "inputs": f"{stable_hash(*(f'{m.folder}/{m.id}' for m in items)):016x}",
    }
    if shard is None:
        with atomic_path(out) as tmp:
            rows = _sample_shards(shards, range(len(shards)), tmp, params)
            return finalize(tmp, [make_part(header, 0, rows)])
    index, count = shard
    if not 0 <= index < count:
        raise ValueError(f"shard index {index} is not in [0, {count})")
    rows = _sample_shards(shards, range(index, len(shards), count), out, params)
    write_json(part_path(out, index), make_part(header, index, rows))
    return None
