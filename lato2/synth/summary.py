"""The synth stage's report.json (what the generated set looks like: histograms, primitive
and operation counts, params) and its summary.json (the DVC metrics: headline numbers)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

import numpy as np

from lato2.config.synth import SynthConfig

# summary.json (DVC metrics): a few headline numbers, so `dvc metrics show` fits a terminal
METRIC_KEYS: tuple[str, ...] = (
    "num_meshes",
    "mean_vertices",
    "fraction_quad_dominant",
    "fraction_all_triangles",
)


def parse_recipe(source: str) -> tuple[list[list[str]], list[str]]:
    """``synth:a+op&b|tri`` -> ([["a", "op"], ["b"]], ["tri"])."""
    if not source.startswith("synth:"):
        raise ValueError(f"not a synth recipe: {source!r}")
    body, _, post = source[len("synth:") :].partition("|")
    return [p.split("+") for p in body.split("&")], post.split("+") if post else []


def _histogram(v: np.ndarray) -> dict[str, int]:
    """Vertex counts in power-of-two bins, e.g. "00064-00127"."""
    hist: Counter[str] = Counter()
    for n in v.tolist():
        lo = 1 << (int(n).bit_length() - 1)
        hist[f"{lo:05d}-{2 * lo - 1:05d}"] += 1  # zero-padded: sorted keys sort by size
    return dict(hist)


def summarize(rows: Sequence[dict[str, object]], seed: int, cfg: SynthConfig) -> dict[str, object]:
    """report.json: deterministic statistics of the manifest rows (no timings: the file is a
    DVC output). It also holds every key of :func:`metrics`."""
    v = np.array([r["num_vertices"] for r in rows], dtype=np.int64)
    faces = np.array([r["num_faces"] for r in rows], dtype=np.float64)
    quad = np.array([r["num_quad"] for r in rows], dtype=np.float64)
    tri = np.array([r["num_tri"] for r in rows], dtype=np.float64)
    ngon = np.array([r["num_ngon"] for r in rows], dtype=np.float64)
    primitives: Counter[str] = Counter()
    operations: Counter[str] = Counter()
    parts: Counter[str] = Counter()
    for r in rows:
        part_ops, post = parse_recipe(str(r["source"]))
        parts[str(len(part_ops))] += 1
        for kind, *ops in part_ops:
            primitives[kind] += 1
            operations.update(ops)
        operations.update(post)
    n = len(rows)

    def frac(mask: np.ndarray) -> float:
        return round(float(mask.mean()), 4) if n else 0.0

    stats = {}
    if n:
        q = np.percentile(v, [0, 10, 50, 90, 100])
        stats = {
            k: round(float(x), 1)
            for k, x in zip(("min", "p10", "median", "p90", "max"), q, strict=True)
        }
        stats["mean"] = round(float(v.mean()), 1)
    return {
        "num_meshes": n,
        "mean_vertices": stats.get("mean", 0.0),
        "seed": seed,
        "max_vertices": cfg.max_vertices,
        "num_vertices": stats,
        "vertex_histogram": _histogram(v),
        "total_faces": {"tri": int(tri.sum()), "quad": int(quad.sum()), "ngon": int(ngon.sum())},
        "fraction_quad_dominant": frac(quad > 0.5 * faces),
        "fraction_all_triangles": frac(tri == faces),
        "fraction_with_ngons": frac(ngon > 0),
        "fraction_watertight": frac(np.array([bool(r["watertight"]) for r in rows])),
        "parts_per_mesh": dict(parts),
        "primitive_counts": dict(primitives),
        "operation_counts": dict(operations),
    }


def metrics(report: dict[str, object]) -> dict[str, object]:
    """summary.json, the stage's DVC metrics: the headline numbers of ``report``."""
    return {k: report[k] for k in METRIC_KEYS}
