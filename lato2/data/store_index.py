"""The store's tables: per-job partial indexes, and the merged index.json, manifest.csv,
summary.json (DVC metrics: headline counts) and report.json (per-reason, per-folder and
per-statistic detail).

A sampling job (one of ``--shard-count``) writes ``index.part-<i>.json`` with one row per mesh
it processed; merging checks that the parts belong to one run and form a complete set, so a
stale or missing part is an error rather than a silently incomplete store.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from lato2.data.split import SPLITS
from lato2.utils.atomic import write_json, write_text

FORMAT = "lato2-samples/1"
PART_GLOB = "index.part-*.json"
STAT_COLUMNS: tuple[str, ...] = (
    "num_input_vertices",
    "num_vertices",
    "num_edges",
    "num_faces",
    "num_tris",
    "num_collisions",
    "num_dropped_faces",
    "num_points",
    "num_coarse",
)
COLUMNS: tuple[str, ...] = (
    "id",
    "status",
    "reason",
    "split",
    "folder",
    "source",
    "shard",
    "local",
) + STAT_COLUMNS
CONSISTENT_KEYS: tuple[str, ...] = ("format", "params", "num_shards", "shard_count", "inputs")
# summary.json (DVC metrics): headline counts only ("split" is one count per split)
METRIC_KEYS: tuple[str, ...] = (
    "num_meshes",
    "num_rejected",
    "num_points",
    "mean_vertices",
    "mean_collisions",
    "split",
)


def part_path(store: Path, shard_index: int) -> Path:
    return store / f"index.part-{shard_index:05d}.json"


def make_part(header: dict[str, Any], shard_index: int, rows: list[dict[str, Any]]) -> dict:
    return {**header, "format": FORMAT, "shard_index": shard_index, "rows": rows}


def load_parts(store: Path) -> list[dict[str, Any]]:
    """All partial indexes of ``store``, checked to be one complete, consistent run."""
    files = sorted(store.glob(PART_GLOB))
    if not files:
        raise FileNotFoundError(f"no {PART_GLOB} in {store}: run `lato2 sample` shards first")
    parts = [json.loads(f.read_text()) for f in files]
    for key in CONSISTENT_KEYS:
        if any(p.get(key) != parts[0].get(key) for p in parts):
            names = ", ".join(f.name for f in files)
            raise ValueError(f"partial indexes disagree on {key!r} (stale parts?): {names}")
    count = parts[0]["shard_count"]
    have = sorted(p["shard_index"] for p in parts)
    if have != list(range(count)):
        missing = sorted(set(range(count)) - set(have))
        raise ValueError(f"{store}: expected {count} partial indexes, missing job(s) {missing}")
    for k in range(parts[0]["num_shards"]):
        if not (store / "shards" / f"{k:05d}").is_dir():
            raise FileNotFoundError(f"{store}: shard {k:05d} is missing")
    return parts


def _manifest_csv(rows: Sequence[dict[str, Any]]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n", extrasaction="raise")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def _reason_kind(reason: str) -> str:
    """``"unreadable mesh: ..."`` -> ``"unreadable mesh"``; drops the per-mesh detail."""
    return reason.split(":", 1)[0].split(" (", 1)[0].strip() or "unknown"


def summarize(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """report.json: mesh/point counts, split and folder counts, rejection reasons, and the
    total and mean over ok meshes of every statistic. It holds every key of :func:`metrics`."""
    ok = [r for r in rows if r["status"] == "ok"]
    mean = (lambda k: sum(r[k] for r in ok) / len(ok)) if ok else (lambda k: 0.0)
    reasons: dict[str, int] = {}
    for r in rows:
        if r["status"] != "ok":
            kind = _reason_kind(str(r["reason"]))
            reasons[kind] = reasons.get(kind, 0) + 1
    folders: dict[str, int] = {}
    for r in ok:
        folders[r["folder"]] = folders.get(r["folder"], 0) + 1
    return {
        "num_meshes": len(ok),
        "num_rejected": len(rows) - len(ok),
        "num_points": sum(r["num_points"] for r in ok),
        "mean_collisions": mean("num_collisions"),
        "mean_vertices": mean("num_vertices"),
        "split": {s: sum(r["split"] == s for r in ok) for s in SPLITS},
        "rejected": reasons,
        "folders": folders,
        "totals": {k: sum(r[k] for r in ok) for k in STAT_COLUMNS},
        "means": {k: mean(k) for k in STAT_COLUMNS},
    }


def metrics(report: dict[str, Any]) -> dict[str, Any]:
    """summary.json, the stage's DVC metrics: the headline counts of ``report``."""
    return {k: report[k] for k in METRIC_KEYS}


def finalize(store: Path, parts: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Write index.json, manifest.csv, summary.json and report.json of ``store``; returns the
    report (:func:`summarize`)."""
    rows = sorted((r for p in parts for r in p["rows"]), key=lambda r: r["id"])
    meshes = {
        r["id"]: {"shard": r["shard"], "local": r["local"], "split": r["split"]}
        for r in rows
        if r["status"] == "ok"
    }
    head = parts[0]
    index = {
        "format": FORMAT,
        "params": head["params"],
        "num_shards": head["num_shards"],
        "meshes": meshes,
    }
    summary = summarize(rows)
    write_json(store / "index.json", index)
    write_text(store / "manifest.csv", _manifest_csv(rows))
    write_json(store / "report.json", summary)
    write_json(store / "summary.json", metrics(summary))
    return summary


def merge_store(store: str | Path) -> dict[str, Any]:
    """``lato2 sample-merge``: combine the partial indexes of a sharded run."""
    store = Path(store)
    return finalize(store, load_parts(store))
