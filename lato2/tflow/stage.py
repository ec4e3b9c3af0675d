"""Stage logic of `lato2 train-tflow`, `lato2 eval-tflow` and `lato2 eval-anchor`
(`lato2 connect` is in `lato2.tflow.connect`).

``train_tflow`` writes into ``out``: ``model.json`` + ``model.safetensors``,
``latent_stats.json`` (the train-split T-VAE latent stats the flow samples in),
``checkpoints/last/``, ``live/``, ``scores.json`` (val split, ground-truth vertices, the
keys of `eval-tvae` plus ``large_*``, ``synth_*``, ``real_*`` and ``references``),
``metrics.json`` (its `HEADLINE`, the DVC metrics) and ``val_wireframes.png``.
"""

from __future__ import annotations

import logging
from functools import partial
from pathlib import Path
from typing import Any

from lato2.config import Params
from lato2.data.latents import LatentStore
from lato2.data.store import SampleStore, open_store
from lato2.flow.trained import load_flow
from lato2.nn.io import load_checked
from lato2.tflow.anchors import ANCHORS, evaluate_anchor
from lato2.tflow.basis import basis_args, latent_basis
from lato2.tflow.data import PackDataset, collate_packs
from lato2.tflow.evaluate import by_source, evaluate_meshes, split_by_size
from lato2.tflow.loss import loss_fn
from lato2.tflow.model import TFlow
from lato2.tflow.sample import LatentStats
from lato2.train.latent_stage import LatentStage, require_same, store_latent_res
from lato2.train.rng import seed_all
from lato2.train.stage_fit import fit_stage
from lato2.tvae.evaluate import mean_scores
from lato2.tvae.model import TVAE
from lato2.tvae.plot import wireframe_png
from lato2.tvae.stage import plot_indices
from lato2.utils.atomic import write_bytes, write_json
from lato2.utils.scores_file import write_scores
from lato2.utils.threads import torch_threads
from lato2.vvae.model import VVAE

log = logging.getLogger(__name__)

# sampled, from the true latent at t = 0.05 (does the flow read z_t?) and the kNN-4 graph; the
# rest (synthetic / real and large meshes apart, ball pivoting): scores.json. Only keys that
# every store has: a store without synthetic (or real) val meshes has no synth_* (real_*).
HEADLINE = {
    "edge_f1": "edge_f1",
    "face_f1": "face_f1",
    "zt05_edge_f1": "references.zt05.edge_f1",
    "knn4_edge_f1": "references.knn4.edge_f1",
}
PLOT_FILE = "val_wireframes.png"
ZT_PROBE = 0.05  # the reference's noise level: near the data end, the answer is in z_t


def _check(params: Params, store: SampleStore, tvae: TVAE) -> None:
    cfg = params.tflow
    require_same({
        "tflow.latent_dim, the T-VAE's": (cfg.latent_dim, tvae.config.latent_dim),
        "tflow.cg_res, the store's grid.latent_res": (cfg.cg_res, store_latent_res(store)),
    })  # fmt: skip
    if cfg.parametrisation == "sketch" and not (
        tvae.config.offset_sketch and tvae.config.sketch_solve_k
    ):
        raise ValueError(
            "tflow.parametrisation 'sketch' needs a T-VAE with offset_sketch and sketch_solve_k > 0"
        )


def _train(store: SampleStore, latents: LatentStore, tvae: TVAE, out: Path, params: Params) -> dict:
    cfg = params.tflow
    val = store.split_indices("val")
    stats = LatentStats(latents.stats["tvae_mean"], latents.stats["tvae_std"])
    basis_fn = None
    if cfg.parametrisation == "sketch":  # the pair labels and basis come with each mesh
        basis_fn = partial(
            latent_basis, tvae.eval(), mean=stats.mean, std=stats.std, **basis_args(cfg)
        )
    data = PackDataset(
        store, latents, cfg.max_vertices, cfg.token_budget, params.data.use_synthetic,
        min_packs=cfg.train.batch_size, basis_fn=basis_fn,
    )  # fmt: skip
    log.info(
        "train-tflow: %d packs of %d meshes (%d skipped: above max_vertices or no latent)",
        len(data),
        sum(len(p) for p in data.packs),
        data.skipped,
    )
    seed_all(cfg.train.seed, "init")  # same initial weights on every fresh run
    result = fit_stage(TFlow(cfg), data, loss_fn, cfg.train, out, collate_packs(cfg.cg_res))
    if result is None:  # another DDP rank: rank 0 writes the outputs
        return {}
    stats.save(out)
    results = evaluate_meshes(result.model, tvae, stats, store, val, params)
    metrics = split_by_size(results, cfg.max_vertices)
    metrics["references"] = reference_scores(result.model, tvae, stats, store, val, params)
    write_scores(out, metrics, HEADLINE)
    shown = [results[val.index(i)] for i in plot_indices(store, val, cfg.plot_meshes)]
    write_bytes(out / PLOT_FILE, wireframe_png(shown))
    return metrics


train_tflow = LatentStage(TVAE, lambda p: p.tflow.num_threads, _check, _train)
"""Train (or resume) the T-Flow on the train split's cached latents; val metrics."""


def reference_scores(
    tflow: TFlow,
    tvae: TVAE,
    stats: LatentStats,
    store: SampleStore,
    indices: list[int],
    params: Params,
) -> dict[str, dict[str, float | int]]:
    """What the sampled T-Flow's scores stand beside, on the same meshes and scorer, real and
    synthetic apart: the classical anchors (kNN-4, ball pivoting) and ``zt05``, one step
    from the true latent noised to t = 0.05 (a flow that reads z_t decodes the truth)."""
    rows = {"zt05": evaluate_meshes(tflow, tvae, stats, store, indices, params, denoise_t=ZT_PROBE)}
    rows.update({a: evaluate_anchor(a, store, indices, params) for a in ANCHORS})
    keys = ("edge_f1", "face_f1")
    means = {k: mean_scores(r) for k, r in rows.items()}
    return {k: {**{s: means[k][s] for s in keys}, **by_source(r, keys)} for k, r in rows.items()}


def eval_tflow(
    checkpoint: str | Path,
    store_path: str | Path,
    out: str | Path,
    params: Params,
    tvae_dir: str | Path,
    split: str | None = None,
    geometry: bool = True,
    steps: int | None = None,
    seed: int | None = None,
    vvae_dir: str | Path | None = None,
) -> dict[str, Any]:
    """T-Flow on any store (or one split): ground-truth vertices, or with ``vvae_dir`` the
    V-VAE's reconstruction of them; means written to ``out``."""
    tflow, stats = load_flow(TFlow, checkpoint)
    tvae, store = load_checked(tvae_dir, TVAE), open_store(store_path)
    vvae = None if vvae_dir is None else load_checked(vvae_dir, VVAE)
    with torch_threads(params.tflow.num_threads):
        results = evaluate_meshes(
            tflow, tvae, stats, store, store.split_indices(split), params,
            geometry=geometry, steps=steps, seed=seed, vvae=vvae,
        )  # fmt: skip
    metrics = split_by_size(results, tflow.config.max_vertices)
    write_json(out, metrics)
    return metrics


def eval_anchor(
    anchor: str,
    store_path: str | Path,
    out: str | Path,
    params: Params,
    split: str | None = None,
) -> dict[str, Any]:
    """A classical anchor (`lato2.tflow.anchors`) on any store; means written to ``out``."""
    store = open_store(store_path)
    metrics = mean_scores(evaluate_anchor(anchor, store, store.split_indices(split), params))
    write_json(out, metrics)
    return metrics
