"""Stage logic of `lato2 train-vflow`.

``train_vflow`` writes into ``out``: ``model.json`` + ``model.safetensors``,
``latent_stats.json`` (the train-split V-VAE latent stats the flow samples in),
``checkpoints/last/``, ``live/``, ``scores.json`` (val meshes generated from their own
stored points at their true vertex count, decoded by the V-VAE and scored against the true
vertices, beside the no-model ``references``: `lato2.vflow.evaluate`) and ``metrics.json``
(its `HEADLINE`, the DVC metrics).
"""

from __future__ import annotations

import logging
from functools import partial
from pathlib import Path

from lato2.config import Params
from lato2.data.latent_stats import LatentStats
from lato2.data.latents import LatentStore
from lato2.data.store import SampleStore
from lato2.train.latent_stage import LatentStage, require_same, store_latent_res
from lato2.train.rng import seed_all
from lato2.train.stage_fit import fit_stage
from lato2.utils.scores_file import write_scores
from lato2.vflow.data import VFlowDataset, collate_vflow
from lato2.vflow.evaluate import evaluate_meshes, mean_scores, reference_scores
from lato2.vflow.loss import loss_fn
from lato2.vflow.model import VFlow
from lato2.vflow.regressor import fit_regressor
from lato2.vflow.sample import VertexModels, sampler_of
from lato2.vvae.model import VVAE

log = logging.getLogger(__name__)

# generation's CD-L1, and decoded vertices against the true ones beside farthest-point thinning
# of the condition (the no-model reference); the rest: scores.json
HEADLINE = {
    "cd_l1": "cd_l1",
    "vertex_cd_l1": "references.flow.cd_l1",
    "fps_vertex_cd_l1": "references.fps.cd_l1",
}


def check_models(params: Params, store: SampleStore, vvae: VVAE) -> None:
    cfg = params.vflow
    require_same({
        "vflow.latent_channels, the V-VAE's": (cfg.latent_channels, vvae.config.latent_channels),
        "vflow.latent_res, the store's grid.latent_res": (cfg.latent_res, store_latent_res(store)),
        "vflow.latent_res, the V-VAE's": (cfg.latent_res, vvae.latent_res),
    })  # fmt: skip


def _train(store: SampleStore, latents: LatentStore, vvae: VVAE, out: Path, params: Params) -> dict:
    cfg = params.vflow
    data = VFlowDataset(store, latents, cfg.max_cells, params.data.use_synthetic)
    log.info("train-vflow: %d meshes (%d above max_cells)", len(data), data.skipped)
    stats = LatentStats(latents.stats["vvae_mean"], latents.stats["vvae_std"])
    seed_all(cfg.train.seed, "init")  # same initial weights on every fresh run
    collate = partial(collate_vflow, res=cfg.latent_res)
    result = fit_stage(VFlow(cfg), data, loss_fn, cfg.train, out, collate)
    if result is None:  # another DDP rank: rank 0 writes the outputs
        return {}
    stats.save(out)
    val = store.split_indices("val")
    sampler = sampler_of(params)
    models = VertexModels(result.model, stats, vvae)
    results = evaluate_meshes(models, store, val, sampler)
    regressor = fit_regressor(((m.cells, m.z, m.points, m.normals) for m in data), cfg.latent_res)
    refs = reference_scores(models, store, val, sampler, regressor, latents)
    metrics = {**mean_scores(results), "references": refs}
    write_scores(out, metrics, HEADLINE)
    return metrics


train_vflow = LatentStage(VVAE, lambda p: p.vflow.num_threads, check_models, _train)
"""Train (or resume) the V-Flow on the train split's cached latents; val metrics."""
