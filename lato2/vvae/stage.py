"""Stage logic of `lato2 train-vvae` and `lato2 eval-vvae` (the commands only parse options).

``train_vvae`` writes into ``out``: ``model.json`` + ``model.safetensors`` (final weights, EMA
when on), ``checkpoints/last/`` (resume after a kill), ``live/`` (dvclive loss curves),
``scores.json`` (val split, `METRIC_KEYS` + ``num_meshes``), ``metrics.json`` (its
`HEADLINE`, the DVC metrics) and ``val_vertices.png``.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import torch
from torch import nn

from lato2.config import Params
from lato2.data.dataset import collate
from lato2.data.store import open_store
from lato2.metrics.threshold import spread
from lato2.nn.io import load_checked, save_model
from lato2.train.rng import seed_all
from lato2.train.stage_fit import fit_stage
from lato2.utils.atomic import write_bytes, write_json
from lato2.utils.scores_file import write_scores
from lato2.utils.threads import torch_threads
from lato2.vvae.batch import check_grid, model_inputs, subsample_points, train_dataset
from lato2.vvae.calibrate import calibrate_thresholds
from lato2.vvae.evaluate import evaluate_meshes, mean_scores
from lato2.vvae.loss import vvae_loss
from lato2.vvae.model import VVAE
from lato2.vvae.plot import reconstruction_png

HEADLINE = {"vertex_f1": "vertex_f1", "cd_l1": "cd_l1"}  # the rest: scores.json
PLOT_FILE = "val_vertices.png"
log = logging.getLogger(__name__)


def train_vvae(store_path: str | Path, out: str | Path, params: Params) -> dict[str, Any]:
    """Train (or resume) the V-VAE on the train split; returns the val metrics."""
    with torch_threads(params.vvae.num_threads):
        return _train_vvae(store_path, out, params)


def _train_vvae(store_path: str | Path, out: str | Path, params: Params) -> dict[str, Any]:
    store, out, cfg = open_store(store_path), Path(out), params.vvae
    fine, latent = params.grid.fine_res, params.grid.latent_res
    check_grid(store, fine, latent, cfg.vertex_pool)
    val = store.split_indices("val")
    seed_all(cfg.train.seed, "init")  # same initial weights on every fresh run
    model = VVAE(cfg, fine, latent)

    def loss_fn(net: nn.Module, batch: dict[str, Any]) -> tuple[torch.Tensor, dict[str, float]]:
        kwargs, targets = model_inputs(subsample_points(batch, cfg.train_points), fine)
        return vvae_loss(net(**kwargs, targets=targets), targets, cfg)

    def eval_fn(net: nn.Module) -> dict[str, float]:
        return mean_scores(evaluate_meshes(net, store, val))

    train = train_dataset(store, params.data.use_synthetic)
    result = fit_stage(model, train, loss_fn, cfg.train, out, collate_fn=collate, eval_fn=eval_fn)
    if result is None:  # another DDP rank: rank 0 writes the outputs
        return {}
    model = result.model
    if cfg.calibrate_meshes:
        idx = [int(train.dataset.index[j]) for j in train.indices]
        picked = spread(idx, cfg.calibrate_meshes)
        model = model.with_thresholds(calibrate_thresholds(model, store, picked))
        save_model(model, out, "model")  # the checkpoint carries the thresholds it was scored at
        log.info(
            "train-vvae: prune thresholds %s (best F1 per level on train meshes)",
            model.config.prune_thresholds,
        )
    results = evaluate_meshes(model, store, val)
    metrics = mean_scores(results)
    write_scores(out, metrics, HEADLINE)
    write_bytes(out / PLOT_FILE, reconstruction_png(results[: cfg.plot_meshes], fine))
    return metrics


def eval_vvae(
    checkpoint: str | Path,
    store_path: str | Path,
    out: str | Path,
    params: Params,
    split: str | None = None,
) -> dict[str, Any]:
    """Encode + decode every mesh of any store (or of one split); the mean scores go to
    ``out`` (JSON). ``checkpoint``: a directory with ``model.json`` + ``model.safetensors``, or
    either file. ``params`` gives the torch threads; the model's own config sets decoding."""
    model = load_checked(checkpoint, VVAE)
    store = open_store(store_path)
    with torch_threads(params.vvae.num_threads):
        metrics = mean_scores(evaluate_meshes(model, store, store.split_indices(split)))
    write_json(out, metrics)
    return metrics
