"""T-Flow scores on stored meshes (paper Table 5 rows 2-3, Table 6).

Per mesh: sample a topology latent for its vertices (the noise seeded by the mesh id), decode
edges with the T-VAE decoder alone (`TVAE.decode_edges`: no ground-truth edges, no encoder),
recover faces and score them with the T-VAE's scorer (`lato2.tvae.evaluate.score_edges`), so
the keys and rules are those of `eval-tvae`. Meshes above ``tflow.max_vertices`` are still
decoded and scored; `split_by_size` reports them apart.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from lato2.config import Params
from lato2.data.dataset import as_tensors, collate
from lato2.data.store import SampleStore
from lato2.metrics.scores import by_source as source_split
from lato2.tflow.connect import decode_sample, face_config
from lato2.tflow.model import TFlow
from lato2.tflow.sample import LatentStats, denoise_topology, sample_topology
from lato2.tvae.evaluate import EVAL_KEYS, MeshResult, mean_scores, score_edges
from lato2.tvae.model import TVAE
from lato2.utils.device import to_device
from lato2.vvae.batch import TRAIN_KEYS, model_inputs
from lato2.vvae.model import VVAE, decoded_vertices


@torch.no_grad()
def evaluate_meshes(
    tflow: TFlow,
    tvae: TVAE,
    stats: LatentStats,
    store: SampleStore,
    indices: Sequence[int],
    params: Params,
    *,
    geometry: bool = True,
    steps: int | None = None,
    seed: int | None = None,
    vvae: VVAE | None = None,
    denoise_t: float | None = None,
) -> list[MeshResult]:
    """Scores of the meshes at store positions ``indices``; c_g from the store's coarse
    structure (``geometry``) or the null token. With ``vvae``, the vertices are the V-VAE's
    reconstruction from the stored points (paper Table 5 row 3; at the true count when
    ``generate.count_control`` is decode, as generation decodes), matched to the true ones
    by fine cell for the edge and face scores. With ``denoise_t``, no sampling: one step from
    the true latent noised to that time (`denoise_topology`, ground-truth vertices only)."""
    if denoise_t is not None and vvae is not None:
        raise ValueError("denoise_t starts from the true latent: ground-truth vertices only")
    cfg = tflow.config  # the sampler it was trained and validated with
    steps = cfg.steps if steps is None else steps
    seed = params.seed if seed is None else seed
    tflow.eval()
    tvae.eval()
    scoring = params.model_copy(update={"topo": face_config(params, tflow)})
    out = []
    for i in indices:
        item = store.get(int(i), keys=(*EVAL_KEYS, "coarse_coords", "fine_coords"))
        v, to_gt = np.asarray(item["vertices"], np.float32), None
        if vvae is not None:
            decode = params.generate.count_control == "decode"
            count = int(item["num_vertices"]) if decode else None
            cells, pos = vvae_vertices(vvae, store, int(i), count)
            v, to_gt = pos.astype(np.float32), match_cells(cells, np.asarray(item["fine_coords"]))
        occ = np.asarray(item["coarse_coords"]) if geometry else None
        if denoise_t is None:
            s = sample_topology(tflow, stats, v, occ, steps, cfg.rescale, seed, item["id"], tvae)
        else:
            edges = np.asarray(item["edges"], np.int64)
            s = denoise_topology(tflow, stats, v, occ, edges, denoise_t, seed, item["id"], tvae)
        pred = decode_sample(tflow, tvae, v, s)
        r = score_edges(
            pred, item, scoring, tvae.config.recover_max_degree, vertices=v, to_gt=to_gt
        )
        out.append(r)
    return out


def vvae_vertices(
    vvae: VVAE, store: SampleStore, i: int, count: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The V-VAE's decoded fine cells ``[n,3]`` and vertex positions ``[n,3]`` of mesh ``i``:
    its ``count`` most probable fine voxels (generation's count control), or its
    thresholds' choice when None (a decoder that reads the surface and little latent keeps
    most of the surface's voxels there)."""
    vvae.eval()
    batch = collate([as_tensors(store.get(i, keys=TRAIN_KEYS))])
    device = next(vvae.parameters()).device
    kwargs, _ = model_inputs(to_device(batch, device), vvae.fine_res)
    return decoded_vertices(vvae(**kwargs, num_vertices=count).decoded, vvae.fine_res)[0]


def match_cells(pred_cells: np.ndarray, gt_cells: np.ndarray) -> np.ndarray:
    """For each predicted fine cell, the index of the true vertex in the same cell, or -1
    (clustering leaves at most one vertex per fine cell, so the match is unique)."""
    index = {tuple(c): j for j, c in enumerate(np.asarray(gt_cells).tolist())}
    return np.array([index.get(tuple(c), -1) for c in np.asarray(pred_cells).tolist()], np.int64)


def split_by_size(results: Sequence[MeshResult], max_vertices: int) -> dict[str, Any]:
    """Mean scores of all meshes, plus the edge and face F1 of those above ``max_vertices``
    (a size never seen in training) as ``large_*``, and of the synthetic and real meshes
    apart (`by_source`), kept flat so metrics tables stay narrow."""
    metrics: dict[str, Any] = {**mean_scores(results), **by_source(results)}
    large = [r for r in results if len(r.vertices) > max_vertices]
    metrics["large_num_meshes"] = len(large)
    if large:
        big = mean_scores(large)
        metrics["large_edge_f1"], metrics["large_face_f1"] = big["edge_f1"], big["face_f1"]
    return metrics


def by_source(
    results: Sequence[MeshResult], keys: Sequence[str] = ("edge_f1", "face_f1")
) -> dict[str, float | int]:
    """`lato2.metrics.scores.by_source` of the meshes' T-VAE scores (`mean_scores`)."""
    ids = [r.id for r in results]
    return source_split(ids, lambda group: mean_scores([results[j] for j in group]), keys)
