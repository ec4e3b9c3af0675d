"""Stage logic of `lato2 train-tvae` and `lato2 eval-tvae` (the commands only parse options).

``train_tvae`` writes into ``out``: ``model.json`` + ``model.safetensors`` (final weights, EMA
when on), ``checkpoints/last/`` (resume after a kill), ``live/`` (dvclive loss curves),
``scores.json`` (val split, `METRIC_KEYS` + ``num_meshes``), ``metrics.json`` (its
`HEADLINE`, the DVC metrics) and ``val_wireframes.png``.
With ``calibrate_meshes`` the saved model's threshold is the one that maximises edge F1 on
that many *train* meshes (`lato2.tvae.calibrate`), chosen before val is scored.

Training candidates (positives, kNN hard negatives, random pairs) are drawn inside the loss
from the global torch RNG, which the trainer seeds, checkpoints and restores: a resumed run
draws exactly what an uninterrupted one would, whatever the number of loader workers.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import torch
from torch import nn
from torch.utils.data import Dataset

from lato2.config import Params
from lato2.config.data import SYNTHETIC_ID_PREFIX
from lato2.config.tvae import TVAEConfig
from lato2.data.store import SampleStore, open_store
from lato2.metrics.threshold import spread
from lato2.nn.io import load_checked, save_model
from lato2.train import LossFn
from lato2.train.rng import seed_all
from lato2.train.stage_fit import fit_stage
from lato2.tvae.batch import collate_meshes
from lato2.tvae.calibrate import calibrate_threshold
from lato2.tvae.evaluate import evaluate_meshes, mean_scores
from lato2.tvae.loss import loss_fn as tvae_loss_fn
from lato2.tvae.model import TVAE
from lato2.tvae.plot import wireframe_png
from lato2.tvae.robustness import noisy_latent_scores
from lato2.utils.atomic import write_bytes, write_json
from lato2.utils.scores_file import write_scores
from lato2.utils.threads import torch_threads

HEADLINE = {"edge_f1": "edge_f1", "face_f1": "face_f1"}  # the rest: scores.json
PLOT_FILE = "val_wireframes.png"
log = logging.getLogger(__name__)


class TopoDataset(Dataset):
    """Train-split meshes as ``{"id", "vertices" [N,3], "edges" [E,2]}`` numpy items.

    Meshes above ``max_vertices`` (and ``synth-*`` ones without ``use_synthetic``) are left
    out; ``skipped`` counts the meshes dropped for size.
    """

    def __init__(self, store: SampleStore, max_vertices: int, use_synthetic: bool) -> None:
        self.store = store
        keep, self.skipped = [], 0
        for i in store.indices("train").tolist():
            if not use_synthetic and store.ids[i].startswith(SYNTHETIC_ID_PREFIX):
                continue
            n = int(store.get(i, keys=())["num_vertices"])
            if n > max_vertices:
                self.skipped += 1
            elif n >= 2:
                keep.append(i)
        if not keep:
            raise ValueError(
                f"{store.path}: no training meshes with 2..{max_vertices} vertices "
                f"(use_synthetic={use_synthetic}, {self.skipped} skipped for size)"
            )
        self.index = keep

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, j: int) -> dict[str, Any]:
        item = self.store.get(self.index[j], keys=("vertices", "edges"))
        return {"id": item["id"], "vertices": item["vertices"], "edges": item["edges"]}


def collate_items(items: list[dict[str, Any]]) -> dict[str, Any]:
    """Keep the meshes as numpy (candidates are drawn in the loss, see the module doc)."""
    return {
        "id": [it["id"] for it in items],
        "meshes": [(it["vertices"], it["edges"]) for it in items],
    }


def make_loss_fn(cfg: TVAEConfig) -> LossFn:
    """``loss_fn(net, batch)`` for `lato2.train.fit`: draw candidates, then the T-VAE loss."""

    def loss_fn(net: nn.Module, batch: dict[str, Any]) -> tuple[torch.Tensor, dict[str, float]]:
        topo = collate_meshes(
            batch["meshes"], cfg.knn_k, cfg.num_random_negatives, torch.default_generator
        )
        return tvae_loss_fn(net, topo)

    return loss_fn


def plot_indices(store: SampleStore, indices: list[int], count: int) -> list[int]:
    """The first ``count`` of ``indices``, real (non-synthetic) meshes first."""
    real = [i for i in indices if not store.ids[i].startswith(SYNTHETIC_ID_PREFIX)]
    return (real + [i for i in indices if i not in set(real)])[:count]


def train_tvae(store_path: str | Path, out: str | Path, params: Params) -> dict[str, Any]:
    """Train (or resume) the T-VAE on the train split; returns the val metrics."""
    with torch_threads(params.tvae.num_threads):
        return _train_tvae(store_path, out, params)


def _train_tvae(store_path: str | Path, out: str | Path, params: Params) -> dict[str, Any]:
    store, out, cfg = open_store(store_path), Path(out), params.tvae
    val = store.split_indices("val")
    data = TopoDataset(store, cfg.max_vertices, params.data.use_synthetic)
    if data.skipped:
        log.warning(
            "train-tvae: %d train meshes above max_vertices=%d skipped in training",
            data.skipped,
            cfg.max_vertices,
        )

    def eval_fn(net: nn.Module) -> dict[str, float]:
        return mean_scores(evaluate_meshes(net, store, val, params))

    loss_fn = make_loss_fn(cfg)
    seed_all(cfg.train.seed, "init")  # same initial weights on every fresh run
    result = fit_stage(TVAE(cfg), data, loss_fn, cfg.train, out, collate_items, eval_fn)
    if result is None:  # another DDP rank: rank 0 writes the outputs
        return {}
    model = result.model
    if result.steps_per_s:
        log.info("train-tvae: %.3f train steps/s", result.steps_per_s)
    if cfg.calibrate_meshes:
        t = calibrate_threshold(model, store, spread(data.index, cfg.calibrate_meshes))
        model = model.with_inference(threshold=t)
        save_model(model, out, "model")  # the checkpoint carries the threshold it was scored at
        log.info("train-tvae: threshold %.3f (best mean edge F1 on train meshes)", t)
    results = evaluate_meshes(model, store, val, params)
    metrics = mean_scores(results)
    write_scores(out, metrics, HEADLINE)
    shown = [results[val.index(i)] for i in plot_indices(store, val, cfg.plot_meshes)]
    write_bytes(out / PLOT_FILE, wireframe_png(shown))
    return metrics


def evaluate_tvae(
    model: TVAE, store: SampleStore | str | Path, params: Params, split: str | None = None
) -> dict[str, Any]:
    """Mean scores of ``model`` on every mesh of ``store`` (or of one split)."""
    s = store if isinstance(store, SampleStore) else open_store(store)
    return mean_scores(evaluate_meshes(model, s, s.split_indices(split), params))


def load_tvae(checkpoint: str | Path) -> TVAE:
    """A T-VAE from a directory with ``model.json`` + ``model.safetensors`` (or either file)."""
    return load_checked(checkpoint, TVAE)


def eval_tvae(
    checkpoint: str | Path,
    store_path: str | Path,
    out: str | Path,
    params: Params,
    split: str | None = None,
    latent_noise: float = 0.0,
) -> dict[str, Any]:
    """`evaluate_tvae` of a saved checkpoint on any store; the means are written to ``out``.
    ``latent_noise > 0`` decodes ``mu + latent_noise * std * eps`` instead
    (`lato2.tvae.robustness`): how an inexact (flow-sampled) latent decodes."""
    model = load_tvae(checkpoint)
    with torch_threads(params.tvae.num_threads):
        if latent_noise > 0:
            store = open_store(store_path)
            idx = store.split_indices(split)
            metrics = mean_scores(noisy_latent_scores(model, store, idx, params, latent_noise))
        else:
            metrics = evaluate_tvae(model, store_path, params, split)
    write_json(out, metrics)
    return metrics


__all__ = [
    "HEADLINE",
    "PLOT_FILE",
    "TopoDataset",
    "eval_tvae",
    "evaluate_tvae",
    "load_tvae",
    "train_tvae",
]
