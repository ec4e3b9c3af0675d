"""`lato2 eval-generate`: generation from stored point clouds, scored against the store's
meshes, beside the Screened Poisson anchor run on the same points in the same call.

Per mesh: the condition is its stored ``face_area`` points + normals (the pool the V-Flow
trains on, `lato2.vflow.data.condition_pool`), S comes from all its stored points (as in
training), N = round(s x its clustered vertex count). Surface scores (CD-L1/L2, HD, |NC|)
use `lato2.metrics.surface_metrics` with ``metrics.num_points`` and the run's seed; a mesh
with no faces scores `NO_SURFACE` (the worst values), so a broken output is never skipped.
The Poisson anchor gets all the stored points and normals (it needs dense, oriented points).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from lato2.config import Params
from lato2.data.store import SampleStore
from lato2.generate.anchor import poisson_mesh
from lato2.generate.pipeline import Models, TooFewVertices, generate
from lato2.generate.plot import GalleryRow
from lato2.mesh.polymesh import PolyMesh
from lato2.mesh.quality import quality_report
from lato2.metrics.sampling import triangle_frames
from lato2.metrics.surface import surface_metrics
from lato2.tvae.evaluate import NO_SURFACE
from lato2.vflow.data import condition_pool
from lato2.vflow.sample import Sampler

ITEM_KEYS = ("points", "normals", "mode", "vertices", "faces_poly_index", "faces_poly_size")
SURFACE_KEYS = ("cd_l1", "cd_l2", "hd", "nc")
QUALITY_KEYS = (  # of `quality_report`, averaged over meshes by `quality_summary`
    "components", "boundary_edge_share", "non_manifold_edges", "non_manifold_vertices",
    "misoriented_edges", "self_intersecting_faces", "small_angle_share", "quad_share",
    "drift_mean", "drift_p99", "surface_drift_mean", "surface_drift_p99",
)  # fmt: skip


def surface_scores(pred: PolyMesh, gt: PolyMesh, params: Params) -> dict[str, float]:
    tris, _ = pred.triangulate()
    if not len(tris) or not float(triangle_frames(pred.vertices, tris)[0].sum()) > 0.0:
        return dict(NO_SURFACE)
    gt_tris, _ = gt.triangulate()
    s = surface_metrics(
        (pred.vertices, tris), (gt.vertices, gt_tris), params.metrics.num_points, params.seed
    )
    return s.as_dict()


def boundary_edge_share(mesh: PolyMesh) -> float:
    """Share of the mesh's edges that border exactly one face (holes, cracks, open rims)."""
    he = mesh.half_edges()
    if not len(he):
        return 1.0
    e = np.sort(he, axis=1)
    e = e[e[:, 0] != e[:, 1]]
    _, counts = np.unique(e[:, 0] * max(mesh.num_vertices, 1) + e[:, 1], return_counts=True)
    return float((counts == 1).mean()) if len(counts) else 1.0


def quad_share(mesh: PolyMesh) -> float:
    return float((mesh.face_size == 4).mean()) if mesh.num_faces else 0.0


@dataclass
class MeshRecord:
    id: str
    requested: int
    scores: dict[str, Any]
    ours: PolyMesh
    truth: PolyMesh
    points: np.ndarray


def evaluate_mesh(
    models: Models, store: SampleStore, i: int, params: Params, sampler: Sampler, scale: float,
    anchor: bool = True,
) -> MeshRecord:  # fmt: skip
    item = store.get(int(i), keys=ITEM_KEYS)
    truth = PolyMesh(
        np.asarray(item["vertices"], np.float64), item["faces_poly_index"], item["faces_poly_size"]
    )
    n = max(4, round(scale * int(item["num_vertices"])))
    pts, nrm = condition_pool(item)
    t0 = time.perf_counter()
    try:
        ours = generate(
            pts, nrm, n, models, params, sampler, item["id"], structure_points=item["points"]
        ).mesh
    except TooFewVertices as err:  # no mesh at all: scored the worst, never skipped
        ours = PolyMesh(err.vertices, np.zeros(0, np.int64), np.zeros(0, np.int64))
    seconds = time.perf_counter() - t0
    s: dict[str, Any] = dict(surface_scores(ours, truth, params))
    s.update(
        requested=n,
        # distinct positions: a bow-tie split (`make_edge_manifold`) copies a vertex, it adds none
        generated=len(np.unique(ours.vertices, axis=0)),
        boundary_edge_share=boundary_edge_share(ours),
        gt_boundary_edge_share=boundary_edge_share(truth),
        quad_share=quad_share(ours),
        gt_quad_share=quad_share(truth),
        num_polygons=ours.num_faces,
        gt_num_polygons=truth.num_faces,
        seconds=seconds,
    )
    if anchor:
        t0 = time.perf_counter()
        p = poisson_mesh(item["points"], item["normals"], n, params.generate.poisson_depth)
        s["poisson_seconds"] = time.perf_counter() - t0
        s.update({f"poisson_{k}": v for k, v in surface_scores(p, truth, params).items()})
        s.update(
            poisson_generated=p.num_vertices,
            poisson_quad_share=quad_share(p),
            poisson_num_polygons=p.num_faces,
            poisson_boundary_edge_share=boundary_edge_share(p),
        )
    # what an artist checks, each mesh against the condition's surface points: the
    # reference of the report written beside our mesh, so the two agree
    meshes = {"ours": ours, "truth": truth, **({"poisson": p} if anchor else {})}
    s["quality"] = {k: quality_report(m, pts) for k, m in meshes.items()}
    return MeshRecord(item["id"], n, s, ours, truth, pts)


def summarize(records: Sequence[MeshRecord], anchor: bool = True) -> dict[str, Any]:
    """The eval-generate JSON: means, median count errors, and ``per_mesh``."""
    if not records:
        raise ValueError("no meshes to evaluate")

    def mean(key: str) -> float:
        return float(np.mean([r.scores[key] for r in records]))

    def rel_err(key: str) -> float:
        return float(np.median([abs(r.scores[key] - r.requested) / r.requested for r in records]))

    out: dict[str, Any] = {k: mean(k) for k in SURFACE_KEYS}
    for k in ("boundary_edge_share", "gt_boundary_edge_share", "quad_share", "gt_quad_share",
              "num_polygons", "gt_num_polygons", "seconds"):  # fmt: skip
        out[k] = mean(k)
    out["vertex_count_rel_err"] = rel_err("generated")
    out["num_meshes"] = len(records)
    if anchor:
        for k in (*SURFACE_KEYS, "quad_share", "num_polygons", "boundary_edge_share", "seconds"):
            out[f"poisson_{k}"] = mean(f"poisson_{k}")
        out["poisson_vertex_count_rel_err"] = rel_err("poisson_generated")
    out["quality"] = quality_summary([r.scores["quality"] for r in records])
    out["per_mesh"] = [
        {"id": r.id, "requested": r.requested, "generated": int(r.scores["generated"]),
         "cd_l1": float(r.scores["cd_l1"])}
        for r in records
    ]  # fmt: skip
    return out


def quality_summary(reports: Sequence[dict[str, dict[str, Any]]]) -> dict[str, Any]:
    """Per mesh kind (ours, truth, poisson): the mean of each `QUALITY_KEYS` report value
    over the meshes where it is defined, and ``meshes_non_manifold`` (meshes with a
    non-manifold edge); for ours, ``drift_p99_excess_max``, the largest excess of a mesh's
    surface drift p99 over its truth's (the truth itself sits about 1.5% of the diagonal off
    its own points, so compare with it, not with zero)."""
    out: dict[str, Any] = {}
    for kind in reports[0]:
        rows = [r[kind] for r in reports]
        means = {}
        for k in QUALITY_KEYS:
            vals = [row[k] for row in rows if row.get(k) is not None]
            means[k] = float(np.mean(vals)) if vals else None
        means["meshes_non_manifold"] = sum(row["non_manifold_edges"] > 0 for row in rows)
        out[kind] = means
    pairs = [(r["ours"]["surface_drift_p99"], r["truth"]["surface_drift_p99"]) for r in reports]
    excess = [a - b for a, b in pairs if a is not None and b is not None]
    out["ours"]["drift_p99_excess_max"] = float(max(excess)) if excess else None
    return out


def gallery_rows(records: Sequence[MeshRecord]) -> list[GalleryRow]:
    return [
        GalleryRow(
            r.id,
            r.points,
            r.ours,
            r.truth,
            f"{r.scores['generated']} v, CD-L1 {r.scores['cd_l1']:.3f}",
        )  # fmt: skip
        for r in records
    ]
