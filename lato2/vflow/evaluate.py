"""V-Flow scores on stored meshes: sample a latent on S from the mesh's own stored points
(the condition) and its vertex count, decode it with the V-VAE, and score the vertices as
`eval-vvae` does (fine-cell P/R/F1, vertex CD-L1/HD), plus the generated count against the
requested one. Sampling is seeded per mesh id, so scores do not depend on which meshes run.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from lato2.data.cells import point_cells
from lato2.data.latents import LatentStore
from lato2.data.store import SampleStore
from lato2.flow import generator_for, noise_like
from lato2.grid import voxelize
from lato2.metrics.scores import by_source
from lato2.metrics.scores import mean_scores as mean_of
from lato2.sparse import SparseTensor
from lato2.utils.seeding import rng_for
from lato2.vflow.condition import farthest_points
from lato2.vflow.data import condition_pool
from lato2.vflow.regressor import CellRegressor
from lato2.vflow.sample import (
    Sampler,
    VertexModels,
    decode_latent,
    generate_vertices,
    on_cells,
    sample_latent,
)
from lato2.vvae.evaluate import score_mesh

METRIC_KEYS = ("vertex_precision", "vertex_recall", "vertex_f1", "cd_l1", "hd", "count_rel_err")


def evaluate_meshes(
    models: VertexModels,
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
        cells = point_cells(item["points"], models.flow.config.latent_res, sampler.dilation)
        _, fine, pos = generate_vertices(models, pts, nrm, n, sampler, item["id"], cells)
        gt = np.asarray(item["vertices"], np.float64)
        scores = score_mesh(fine, pos, gt, models.vae.fine_res)
        scores["count_rel_err"] = abs(len(pos) - n) / n
        scores["requested"], scores["generated"] = n, len(pos)
        out.append(scores)
    return out


REFERENCES = ("posterior", "other_condition", "constant", "gaussian", "regressor", "fps", "random")
"""What a V-Flow score stands beside, each scored as the flow's samples are:
- ``posterior``: the mesh's cached V-VAE posterior mean, decoded: the ceiling, what a
  perfect flow would reach (left out when no latent cache is given);
- ``other_condition``: the flow on the mesh's own S and count, with another val mesh's
  condition (the condition gap: a flow that ignores its condition scores the same);
- ``constant``: the train-mean latent on every cell of S, decoded;
- ``gaussian``: a draw from the train per-channel mean and std on S, decoded;
- ``regressor``: the per-cell ridge map from the cell's condition points, fitted on the
  train split (`lato2.vflow.regressor`), decoded: what the condition predicts of the latent
  with no flow (left out when no regressor is given);
- ``fps``: the condition cloud thinned to N by farthest points (no model);
- ``random``: N random condition points (no model)."""
REFERENCE_KEYS = ("vertex_f1", "cd_l1", "surface_dist")


def reference_scores(
    models: VertexModels,
    store: SampleStore,
    indices: Sequence[int],
    sampler: Sampler,
    regressor: CellRegressor | None = None,
    latents: LatentStore | None = None,
) -> dict[str, dict[str, float | int]]:
    """Per source (``flow`` and each of `REFERENCES`; ``regressor`` and ``posterior`` only
    when their regressor or latent cache is given), mean
    `REFERENCE_KEYS` over the meshes at ``indices``, and the synthetic and real meshes apart
    (`lato2.metrics.scores.by_source`: ``synth_*``, ``real_*``, ``*_num_meshes``).
    ``surface_dist`` is the mean distance of a generated vertex to the nearest stored
    surface point."""
    from scipy.spatial import cKDTree

    items = [store.get(int(i), keys=("points", "normals", "mode", "vertices")) for i in indices]
    given = {"regressor": regressor is not None, "posterior": latents is not None}
    kinds = [k for k in ("flow", *REFERENCES) if given.get(k, True)]
    rows: dict[str, list[dict[str, float]]] = {k: [] for k in kinds}
    for j, item in enumerate(items):
        other = items[(j + 1) % len(items)]
        gt = np.asarray(item["vertices"], np.float64)
        tree = cKDTree(np.asarray(item["points"], np.float64))
        refs = _reference_vertices(models, item, other, sampler, regressor, latents)
        fine_res = models.vae.fine_res
        for kind, pos in refs.items():
            scores = score_mesh(voxelize(pos, fine_res), pos, gt, fine_res)
            scores["surface_dist"] = float(tree.query(pos)[0].mean()) if len(pos) else 1.0
            rows[kind].append(scores)
    ids = [item["id"] for item in items]
    out: dict[str, dict[str, float | int]] = {}
    for kind, rs in rows.items():
        out[kind] = {k: float(np.mean([r[k] for r in rs])) for k in REFERENCE_KEYS}
        out[kind].update(
            by_source(
                ids, lambda g, rs=rs: mean_of([rs[j] for j in g], REFERENCE_KEYS), REFERENCE_KEYS
            )
        )
    return out


def _reference_vertices(
    models: VertexModels,
    item: dict,
    other: dict,
    sampler: Sampler,
    regressor: CellRegressor | None,
    latents: LatentStore | None,
) -> dict[str, np.ndarray]:
    """Vertex positions ``[n,3]`` of the flow and of each reference for one store item."""
    vflow, stats, vvae = models.flow, models.stats, models.vae
    n, key = int(item["num_vertices"]), item["id"]
    pts, nrm = condition_pool(item)
    cells = point_cells(item["points"], vflow.config.latent_res, sampler.dilation)
    count = n if sampler.count_decode else None

    def flow(p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """The flow's sample for the condition ``p`` (+ ``q``), always on the mesh's own S
        and decoded on its own surface: only the flow's condition changes."""
        z = sample_latent(
            vflow, stats, cells, p, q, n, sampler.steps, sampler.cfg, sampler.seed, key,
            sampler.rescale,
        )  # fmt: skip
        return decode(z)

    def decode(z: SparseTensor) -> np.ndarray:
        return decode_latent(vvae, z, count, pts, nrm)[1]

    device = next(vvae.parameters()).device
    mean = torch.as_tensor(stats.mean, dtype=torch.float32, device=device)
    std = torch.as_tensor(stats.std, dtype=torch.float32, device=device)
    gen = generator_for(sampler.seed, "vflow-reference", key)
    noise = noise_like((len(cells), len(mean)), gen, device)
    res = vflow.config.latent_res
    pick = rng_for(sampler.seed, "vflow-reference", key).choice(len(pts), min(n, len(pts)), False)
    fps = farthest_points(torch.as_tensor(pts, dtype=torch.float64)[None], min(n, len(pts)))[0]
    constant = on_cells(cells, mean.repeat(len(cells), 1), res)
    gaussian = on_cells(cells, mean + std * noise, res)
    out = {
        "flow": flow(pts, nrm),
        "other_condition": flow(*condition_pool(other)),
        "constant": decode(constant),
        "gaussian": decode(gaussian),
        "fps": pts[fps.numpy()].astype(np.float64),
        "random": pts[pick].astype(np.float64),
    }
    if regressor is not None:
        z = torch.as_tensor(regressor.predict(cells, pts, nrm), device=device)
        out["regressor"] = decode(on_cells(cells, mean + std * z, res))
    if latents is not None:
        lat = latents.get(latents.position(key), keys=("coords", "feats"))
        feats = torch.as_tensor(np.asarray(lat["feats"], np.float32), device=device)
        out["posterior"] = decode(on_cells(np.asarray(lat["coords"]), feats, res))
    return out


def mean_scores(results: Sequence[dict[str, float]]) -> dict[str, float]:
    """Means of every key plus ``num_meshes`` and the median count error."""
    m = mean_of(results, METRIC_KEYS)
    m["count_rel_err_median"] = float(np.median([r["count_rel_err"] for r in results]))
    return m
