"""Reconstruction scores of a V-VAE on stored meshes (encode, decode without teacher forcing).

Occupancy (P/R/F1/IoU) compares fine cells; ``cd_l1``/``hd`` use the decoded positions (cell
centre + offset); ``cd_l1_no_offset`` the cell centres alone, so the offset head's gain shows.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from lato2.data.dataset import as_tensors, collate
from lato2.data.store import SampleStore
from lato2.metrics import vertex_metrics
from lato2.metrics.scores import mean_scores as mean_of
from lato2.utils.device import to_device
from lato2.vvae.batch import EVAL_KEYS, check_grid, model_inputs
from lato2.vvae.model import VVAE, decoded_vertices

METRIC_KEYS: tuple[str, ...] = (
    "vertex_precision",
    "vertex_recall",
    "vertex_f1",
    "vertex_iou",
    "cd_l1",
    "hd",
    "cd_l1_no_offset",
)


@dataclass(frozen=True)
class MeshResult:
    id: str
    pred_cells: np.ndarray  # [n,3] int64 decoded fine cells
    gt_cells: np.ndarray  # [m,3] int64 true fine cells
    scores: dict[str, float]


def score_mesh(pred_cells: np.ndarray, pred_pos: np.ndarray, gt: np.ndarray, res: int) -> dict:
    cells = vertex_metrics(pred_cells, gt, res)
    pos = vertex_metrics(pred_pos, gt, res)
    return {
        "vertex_precision": cells.precision,
        "vertex_recall": cells.recall,
        "vertex_f1": cells.f1,
        "vertex_iou": cells.iou,
        "cd_l1": pos.cd_l1,
        "hd": pos.hd,
        "cd_l1_no_offset": cells.cd_l1,
    }


@torch.no_grad()
def evaluate_meshes(
    model: VVAE, store: SampleStore, indices: Sequence[int], batch_size: int = 4
) -> list[MeshResult]:
    """Scores of the meshes at store positions ``indices`` (model put in eval mode)."""
    check_grid(store, model.fine_res, model.latent_res, model.config.vertex_pool)
    model.eval()
    device = next(model.parameters()).device
    out: list[MeshResult] = []
    for s in range(0, len(indices), batch_size):
        items = [store.get(int(i), keys=EVAL_KEYS) for i in indices[s : s + batch_size]]
        batch = collate([as_tensors(it) for it in items])
        kwargs, _ = model_inputs(to_device(batch, device), model.fine_res)
        decoded = model(**kwargs).decoded
        for it, (cells, pos) in zip(items, decoded_vertices(decoded, model.fine_res), strict=True):
            gt = np.asarray(it["vertices"], dtype=np.float64)
            scores = score_mesh(cells, pos, gt, model.fine_res)
            out.append(MeshResult(it["id"], cells, np.asarray(it["fine_coords"], np.int64), scores))
    return out


def mean_scores(results: Sequence[MeshResult]) -> dict[str, float]:
    """Mean of every metric key plus ``num_meshes``; an empty set is an error."""
    return mean_of([r.scores for r in results], METRIC_KEYS)
