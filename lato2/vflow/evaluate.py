"""V-Flow scores on stored meshes: sample a latent on S from the mesh's own stored points
(the condition) and its vertex count, decode it with the V-VAE, and score the vertices as
`eval-vvae` does (fine-cell P/R/F1, vertex CD-L1/HD), plus the generated count against the
requested one. Sampling is seeded per mesh id, so scores do not depend on which meshes run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from lato2.data.cells import point_cells
from lato2.data.latent_stats import LatentStats
from lato2.data.store import SampleStore
from lato2.metrics.scores import mean_scores as mean_of
from lato2.vflow.data import condition_pool
from lato2.vflow.model import VFlow
from lato2.vflow.sample import sample_latent
from lato2.vvae.evaluate import score_mesh
from lato2.vvae.model import VVAE, decoded_vertices

METRIC_KEYS = ("vertex_precision", "vertex_recall", "vertex_f1", "cd_l1", "hd", "count_rel_err")


@dataclass(frozen=True)
class Sampler:
    """How a flow is sampled: Euler steps, CFG weight, time rescale, seed, S's dilation."""

    steps: int
    cfg: float
    rescale: float
    seed: int
    dilation: int = 0
    count_decode: bool = False  # the V-VAE keeps the N most probable voxels (`VVAE.decode`)


@torch.no_grad()
def generate_vertices(
    vflow: VFlow,
    vvae: VVAE,
    stats: LatentStats,
    points: np.ndarray,
    normals: np.ndarray | None,
    num_vertices: int,
    sampler: Sampler,
    key: str,
    structure_points: np.ndarray | None = None,
    oversample: int = 1,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """S from the cloud (``structure_points``, default ``points``), the V-Flow's latent on
    S for the condition ``points`` (+ ``normals``), the V-VAE's decoding: (S cells [C,3],
    fine cells [n,3], vertex positions [n,3]) in [-0.5, 0.5]. With count control at
    decoding the V-VAE keeps ``oversample`` x ``num_vertices`` voxels (candidates that
    `lato2.generate.refine.thin` brings back to the count); the V-Flow's count factor is
    ``num_vertices`` either way."""
    src = points if structure_points is None else structure_points
    cells = point_cells(src, vflow.config.latent_res, sampler.dilation)
    z = sample_latent(
        vflow, stats, cells, points, normals, num_vertices,
        sampler.steps, sampler.cfg, sampler.seed, key, sampler.rescale,
    )  # fmt: skip
    vvae.eval()
    count = num_vertices * oversample if sampler.count_decode else None
    fine, pos = decoded_vertices(vvae.decode(z, num_vertices=count), vvae.fine_res)[0]
    return cells, fine, pos


def evaluate_meshes(
    vflow: VFlow,
    vvae: VVAE,
    stats: LatentStats,
    store: SampleStore,
    indices: Sequence[int],
    sampler: Sampler,
    count_scale: float = 1.0,
) -> list[dict[str, float]]:
    """Per mesh at ``indices``: vertex scores against its true vertices, at the requested
    count ``round(count_scale * N)``."""
    out = []
    for i in indices:
        item = store.get(int(i), keys=("points", "normals", "mode", "vertices"))
        n = max(1, round(count_scale * int(item["num_vertices"])))
        pts, nrm = condition_pool(item)
        _, fine, pos = generate_vertices(
            vflow, vvae, stats, pts, nrm, n, sampler, item["id"], item["points"]
        )
        gt = np.asarray(item["vertices"], np.float64)
        scores = score_mesh(fine, pos, gt, vvae.fine_res)
        scores["count_rel_err"] = abs(len(pos) - n) / n
        scores["requested"], scores["generated"] = n, len(pos)
        out.append(scores)
    return out


def mean_scores(results: Sequence[dict[str, float]]) -> dict[str, float]:
    """Means of every key plus ``num_meshes`` and the median count error."""
    m = mean_of(results, METRIC_KEYS)
    m["count_rel_err_median"] = float(np.median([r["count_rel_err"] for r in results]))
    return m
