"""Write the latent cache: per mesh, the V-VAE posterior mean on its latent cells and the
T-VAE posterior mean per vertex, so the flows train without running the VAE encoders.

Layout of ``LATENTS/`` (the sample store's conventions, ``store_write``):

- ``shards/<k:05d>/``: one Zarr v3 group per ``meshes_per_shard`` meshes (in id order) with
  ``coords`` int32 [C, 3] (latent-grid cell indices), ``feats`` float32 [C, ch] (V-VAE) and
  ``tfeats`` float32 [V, d] (T-VAE, in the sample store's vertex order), each concatenated over
  the group's meshes; ``offsets`` int64 [M+1, 2] gives mesh j's rows, column a for
  ``attrs["offset_columns"][a]`` ("cells" for coords/feats, "vertices" for tfeats). Group
  attributes hold ``ids``, ``splits`` and ``num_vertices`` (the mesh's vertex count, which an
  absent T-VAE latent does not change). Sharding codec around zstd chunks, as the sample store.
- ``index.json``: id -> shard, local index, split, cell and vertex counts and which latents
  are present; the channel counts and the caller's ``attrs`` (e.g. the VAE checkpoints used).
- ``stats.json``: per-channel mean and std of ``feats`` over all cells and of ``tfeats`` over
  all vertices of the **train** meshes only, so normalisation never sees held-out data.

Either latent may be absent for a mesh (a mesh too big for the T-VAE gets ``tfeats`` [0, d]);
``index.json`` records it (``has_vvae``, ``has_tvae``). The folder is built in a temporary
sibling and renamed into place; the same items give the same bytes.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import zarr

from lato2.data.latent_stats import Moments
from lato2.data.split import SPLITS
from lato2.data.store_write import (  # the sample store's chunking, sharding codec and zstd
    MESH_CHUNK_ROWS,
    _write_array,
)
from lato2.utils.atomic import atomic_path, write_json

FORMAT = "lato2-latents/1"
OFFSET_COLUMNS: tuple[str, ...] = ("cells", "vertices")
ARRAYS: dict[str, str] = {"coords": "cells", "feats": "cells", "tfeats": "vertices"}
STATS_SPLIT = "train"


def _latent(item: Mapping[str, Any], key: str, width: int | None) -> np.ndarray:
    """``item[key]`` as a finite float32 [n, width] array."""
    x = np.asarray(item[key])
    if x.ndim != 2 or (width is not None and x.shape[1] != width):
        want = f"[n, {width}]" if width is not None else "[n, ch]"
        raise ValueError(f"mesh {item['id']!r}: {key} has shape {x.shape}, expected {want}")
    if not np.issubdtype(x.dtype, np.floating) or not np.isfinite(x).all():
        raise ValueError(f"mesh {item['id']!r}: {key} must be finite floats ({x.dtype})")
    return x.astype(np.float32, copy=False)


def _mesh(item: Mapping[str, Any], widths: dict[str, int]) -> dict[str, Any]:
    """One validated mesh; ``widths`` (feats/tfeats channels) is set from the first mesh."""
    mesh_id = item["id"]
    if not isinstance(mesh_id, str) or not mesh_id:
        raise ValueError(f"mesh id must be a non-empty str, got {mesh_id!r}")
    if item["split"] not in SPLITS:
        raise ValueError(f"mesh {mesh_id!r}: split {item['split']!r} is not one of {SPLITS}")
    coords = np.asarray(item["coords"])
    if coords.ndim != 2 or coords.shape[1] != 3 or not np.issubdtype(coords.dtype, np.integer):
        raise ValueError(f"mesh {mesh_id!r}: coords must be int [C, 3], got {coords.dtype}")
    if len(coords) and (coords.min() < 0 or coords.max() > np.iinfo(np.int32).max):
        raise ValueError(f"mesh {mesh_id!r}: coords must be non-negative int32 cell indices")
    feats = _latent(item, "feats", widths.get("feats"))
    tfeats = _latent(item, "tfeats", widths.get("tfeats"))
    widths.setdefault("feats", feats.shape[1])
    widths.setdefault("tfeats", tfeats.shape[1])
    if len(feats) != len(coords):
        raise ValueError(f"mesh {mesh_id!r}: {len(coords)} coords but {len(feats)} feats rows")
    num_vertices = int(item.get("num_vertices", len(tfeats)))
    if len(tfeats) not in (0, num_vertices):
        raise ValueError(
            f"mesh {mesh_id!r}: tfeats has {len(tfeats)} rows for {num_vertices} vertices"
        )
    return {
        "id": mesh_id,
        "split": item["split"],
        "num_vertices": num_vertices,
        "coords": coords.astype(np.int32),
        "feats": feats,
        "tfeats": tfeats,
    }


def _write_shard(
    path: Path, meshes: list[dict[str, Any]], widths: dict[str, int], level: int
) -> None:
    group = zarr.open_group(store=str(path), mode="w", zarr_format=3)
    group.attrs.update(
        {
            "ids": [m["id"] for m in meshes],
            "num_vertices": [m["num_vertices"] for m in meshes],
            "offset_columns": list(OFFSET_COLUMNS),
            "splits": [m["split"] for m in meshes],
        }
    )
    offsets = np.zeros((len(meshes) + 1, len(OFFSET_COLUMNS)), np.int64)
    offsets[1:, 0] = np.cumsum([len(m["coords"]) for m in meshes])
    offsets[1:, 1] = np.cumsum([len(m["tfeats"]) for m in meshes])
    layout = {"coords": (3, np.int32), "feats": (widths["feats"], np.float32)}
    layout["tfeats"] = (widths["tfeats"], np.float32)
    for name in ARRAYS:
        width, dtype = layout[name]  # the empty part keeps dtype and width if all are empty
        data = np.concatenate([m[name] for m in meshes] + [np.zeros((0, width), dtype)])
        _write_array(group, name, data, MESH_CHUNK_ROWS, level)
    _write_array(group, "offsets", offsets, MESH_CHUNK_ROWS, level)


def _groups(
    items: Iterable[Mapping[str, Any]], per: int, widths: dict[str, int]
) -> Iterator[list[dict[str, Any]]]:
    """Validated meshes in shard-sized lists; ids must be strictly increasing (the sample
    store's order), which keeps the shard layout a function of the set of meshes."""
    batch: list[dict[str, Any]] = []
    last: str | None = None
    for item in items:
        mesh = _mesh(item, widths)
        if last is not None and mesh["id"] <= last:
            raise ValueError(f"mesh ids must be strictly increasing: {mesh['id']!r} after {last!r}")
        last = mesh["id"]
        batch.append(mesh)
        if len(batch) == per:
            yield batch
            batch = []
    if batch:
        yield batch


def _stats(moments: dict[str, Moments]) -> dict[str, Any]:
    out: dict[str, Any] = {"split": STATS_SPLIT}
    for kind, m in moments.items():
        out[f"{kind}_mean"] = m.mean.tolist()
        out[f"{kind}_std"] = m.std().tolist()
        out[f"{kind}_count"] = m.count
    return out


def write_latents(
    out_dir: str | Path,
    items: Iterable[Mapping[str, Any]],
    meshes_per_shard: int = 64,
    extra_attrs: Mapping[str, Any] | None = None,
    zstd_level: int = 3,
) -> dict[str, Any]:
    """Write the latent store ``out_dir`` (replacing any previous one) from ``items``: dicts
    with ``id``, ``split``, ``coords`` [C, 3], ``feats`` [C, ch], ``tfeats`` [V, d] (or [0, d])
    and optionally ``num_vertices`` (default V), in increasing id order. Items are consumed one
    shard at a time. ``extra_attrs`` (JSON) is recorded in ``index.json``. Returns a summary.
    """
    if meshes_per_shard < 1:
        raise ValueError(f"meshes_per_shard must be >= 1, got {meshes_per_shard}")
    out_dir = Path(out_dir)
    widths: dict[str, int] = {}
    meshes: dict[str, dict[str, Any]] = {}
    moments: dict[str, Moments] = {}
    with atomic_path(out_dir) as tmp:
        k = -1
        for k, group in enumerate(_groups(items, meshes_per_shard, widths)):
            if not moments:
                moments = {"vvae": Moments(widths["feats"]), "tvae": Moments(widths["tfeats"])}
            _write_shard(tmp / "shards" / f"{k:05d}", group, widths, zstd_level)
            for j, m in enumerate(group):
                meshes[m["id"]] = _index_entry(m, k, j)
                if m["split"] == STATS_SPLIT:
                    moments["vvae"].add(m["feats"])
                    moments["tvae"].add(m["tfeats"])
        if k < 0:
            raise ValueError(f"no latents to write to {out_dir}")
        stats = _stats(moments)
        index = {
            "attrs": dict(extra_attrs or {}),
            "channels": {"vvae": widths["feats"], "tvae": widths["tfeats"]},
            "format": FORMAT,
            "meshes": meshes,
            "meshes_per_shard": meshes_per_shard,
            "num_shards": k + 1,
        }
        write_json(tmp / "stats.json", stats)
        write_json(tmp / "index.json", index)
    return _summary(meshes, stats)


def _index_entry(m: dict[str, Any], shard: int, local: int) -> dict[str, Any]:
    return {
        "has_tvae": len(m["tfeats"]) > 0,
        "has_vvae": len(m["feats"]) > 0,
        "local": local,
        "num_cells": len(m["coords"]),
        "num_vertices": m["num_vertices"],
        "shard": shard,
        "split": m["split"],
    }


def _summary(meshes: dict[str, dict[str, Any]], stats: dict[str, Any]) -> dict[str, Any]:
    """Counts for dvc metrics: meshes per split, missing latents, train rows in the stats."""
    entries = list(meshes.values())
    return {
        "meshes": len(entries),
        "split": {s: sum(e["split"] == s for e in entries) for s in SPLITS},
        "missing_vvae": sum(not e["has_vvae"] for e in entries),
        "missing_tvae": sum(not e["has_tvae"] for e in entries),
        "stats_rows": {"vvae": stats["vvae_count"], "tvae": stats["tvae_count"]},
    }
