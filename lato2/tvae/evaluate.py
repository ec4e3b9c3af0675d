"""T-VAE reconstruction scores on stored meshes (paper Table 2, row 1: ground-truth vertices).

Per mesh: encode the true connectivity, decode every pair (chunked, the model's ``pair_mode``
and ``threshold``), recover polygon faces from the predicted edges and their probabilities,
and compare with the stored polygon mesh: edge and face P/R/F1 as sets, and the surface
metrics (CD-L2, CD-L1, HD, |NC|) of the recovered mesh against the true one.

A prediction with no surface (no faces, or zero area) has no nearest neighbours to measure;
it gets the worst value any surface in the unit box can get (`NO_SURFACE`): CD-L1 = HD =
sqrt(3), CD-L2 = 3, |NC| = 0. Means over a set therefore never hide a failed mesh.

Stored polygons that repeat a corner (vertex clustering can fold a quad into ``a b c b``) have
no place in a simple graph's face set and no canonical form; they are left out of the true
face set (`simple_polygons`), so the face score counts only faces a graph can express.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from lato2.config import Params
from lato2.data.store import SampleStore
from lato2.mesh.polymesh import PolyMesh
from lato2.metrics import polygon_prf, set_prf, surface_metrics
from lato2.metrics.sampling import triangle_frames
from lato2.metrics.scores import mean_scores as mean_of
from lato2.topology.faces import recover_faces
from lato2.tvae.model import TVAE
from lato2.tvae.pairs import PairScores

METRIC_KEYS: tuple[str, ...] = (
    "edge_precision",
    "edge_recall",
    "edge_f1",
    "face_precision",
    "face_recall",
    "face_f1",
    "cd_l2",
    "cd_l1",
    "hd",
    "nc",
)
EVAL_KEYS = ("vertices", "edges", "faces_tri", "faces_poly_index", "faces_poly_size")
NO_SURFACE = {"cd_l1": math.sqrt(3.0), "cd_l2": 3.0, "hd": math.sqrt(3.0), "nc": 0.0}


@dataclass(frozen=True)
class MeshResult:
    id: str
    vertices: np.ndarray  # [V,3] float64, the true vertices (shared by both meshes)
    gt_edges: np.ndarray  # [E,2] int64 i<j
    pred_edges: np.ndarray  # [E',2] int64 i<j
    faces: list[list[int]]  # recovered polygons
    scores: dict[str, float]


def simple_polygons(mesh: PolyMesh) -> list[np.ndarray]:
    """The polygons of ``mesh`` whose corners are distinct."""
    return [p for p in mesh.polygons() if len(np.unique(p)) == len(p)]


def _surface(pred: PolyMesh, gt_vertices: np.ndarray, gt_tris: np.ndarray, params: Params) -> dict:
    tris, _ = pred.triangulate()
    if not len(tris) or not float(triangle_frames(pred.vertices, tris)[0].sum()) > 0.0:
        return dict(NO_SURFACE)
    s = surface_metrics(
        (pred.vertices, tris), (gt_vertices, gt_tris), params.metrics.num_points, params.seed
    )
    return s.as_dict()


def score_mesh(model: TVAE, item: dict, params: Params) -> MeshResult:
    """Reconstruct one store item's connectivity and score it against the item."""
    v = np.asarray(item["vertices"], np.float64)
    pred = model.reconstruct(v, np.asarray(item["edges"], np.int64).reshape(-1, 2))
    return score_edges(pred, item, params, model.config.recover_max_degree)


def score_edges(
    pred: PairScores,
    item: dict,
    params: Params,
    max_degree: float,
    faces: list[list[int]] | None = None,
    vertices: np.ndarray | None = None,
    to_gt: np.ndarray | None = None,
) -> MeshResult:
    """Score predicted edges: faces are recovered from them (or given, for a method that
    makes its own, such as ball pivoting) and compared with the item's polygons, the surface
    with its triangles. Any predictor of edges (the T-VAE, the T-Flow, an anchor) is scored
    here.

    The edges index the item's own vertices, or ``vertices`` (a predicted set, e.g. the
    V-VAE's) with ``to_gt`` giving each one's true vertex (-1: none). Edges and faces are
    then compared in true indices; those touching an unmatched vertex count as wrong."""
    gt_v = np.asarray(item["vertices"], np.float64)
    v = gt_v if vertices is None else np.asarray(vertices, np.float64)
    to_gt = np.arange(len(v)) if to_gt is None else np.asarray(to_gt, np.int64)
    gt_e = np.asarray(item["edges"], np.int64).reshape(-1, 2)
    pred_e, probs = pred.edges.cpu().numpy(), pred.probs.cpu().numpy()
    # A graph far denser than any mesh (an untrained model) would make cycle search explode.
    too_dense = 2 * len(pred_e) > max_degree * max(len(v), 1)
    if faces is None:
        faces = (
            []
            if too_dense
            else recover_faces(v, pred_e, probs, params.topo.max_face_sides, params.topo)
        )
    gt = PolyMesh(gt_v, item["faces_poly_index"], item["faces_poly_size"])
    edge = set_prf(_in_gt(pred_e, to_gt, len(gt_v)), gt_e)
    face = polygon_prf(
        [_in_gt(np.asarray(f), to_gt, len(gt_v)) for f in faces], simple_polygons(gt)
    )
    scores = {
        "edge_precision": edge.precision,
        "edge_recall": edge.recall,
        "edge_f1": edge.f1,
        "face_precision": face.precision,
        "face_recall": face.recall,
        "face_f1": face.f1,
        **_surface(PolyMesh.from_polygons(v, faces), gt_v, np.asarray(item["faces_tri"]), params),
    }
    return MeshResult(str(item["id"]), v, gt_e, pred_e, faces, scores)


def _in_gt(rows: np.ndarray, to_gt: np.ndarray, n_gt: int) -> np.ndarray:
    """Predicted index rows in true indices; an unmatched corner becomes a fresh index past
    the true ones (distinct per predicted vertex), so the row can never match a true one."""
    mapped = to_gt[rows]
    return np.where(mapped >= 0, mapped, n_gt + rows)


@torch.no_grad()
def evaluate_meshes(
    model: TVAE, store: SampleStore, indices: Sequence[int], params: Params
) -> list[MeshResult]:
    """Scores of the meshes at store positions ``indices`` (the model is put in eval mode)."""
    if not isinstance(model, TVAE):
        raise TypeError(f"expected a TVAE, got {type(model).__name__}")
    model.eval()
    return [score_mesh(model, store.get(int(i), keys=EVAL_KEYS), params) for i in indices]


def mean_scores(results: Sequence[MeshResult]) -> dict[str, float]:
    """Mean of every metric key plus ``num_meshes``; an empty set is an error."""
    return mean_of([r.scores for r in results], METRIC_KEYS)
