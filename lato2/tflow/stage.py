"""Stage logic of `lato2 train-tflow`, `lato2 eval-tflow` and `lato2 connect`.

``train_tflow`` writes into ``out``: ``model.json`` + ``model.safetensors``,
``latent_stats.json`` (the train-split T-VAE latent stats the flow samples in),
``checkpoints/last/``, ``live/``, ``metrics.json`` (val split, ground-truth vertices, the
keys of `eval-tvae` plus ``large_*``) and ``val_wireframes.png``.
"""

from __future__ import annotations

import logging
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from lato2.config import Params
from lato2.data.latents import open_latents
from lato2.data.store import SampleStore, open_store
from lato2.mesh.normalize import bbox_transform
from lato2.mesh.points import MESH_FORMATS, load_points, save_mesh
from lato2.mesh.polymesh import PolyMesh
from lato2.nn.io import load_checked
from lato2.tflow.anchors import evaluate_anchor
from lato2.tflow.basis import latent_basis
from lato2.tflow.data import PackDataset, collate_packs
from lato2.tflow.evaluate import evaluate_meshes, predict_edges, split_by_size
from lato2.tflow.loss import loss_fn
from lato2.tflow.model import TFlow
from lato2.tflow.sample import LatentStats, structure_of
from lato2.topology.faces import recover_faces
from lato2.train.rng import seed_all
from lato2.train.stage_fit import fit_stage
from lato2.tvae.evaluate import mean_scores
from lato2.tvae.model import TVAE
from lato2.tvae.pairs import PairScores
from lato2.tvae.plot import wireframe_png
from lato2.tvae.stage import plot_indices
from lato2.utils.atomic import write_bytes, write_json
from lato2.utils.threads import torch_threads
from lato2.vvae.model import VVAE

METRICS_FILE = "metrics.json"
PLOT_FILE = "val_wireframes.png"
log = logging.getLogger(__name__)


def _check(params: Params, store: SampleStore, tvae: TVAE) -> None:
    cfg = params.tflow
    if cfg.latent_dim != tvae.config.latent_dim:
        raise ValueError(
            f"tflow.latent_dim {cfg.latent_dim} != the T-VAE's latent_dim {tvae.config.latent_dim}"
        )
    if cfg.parametrisation == "sketch" and not (
        tvae.config.offset_sketch and tvae.config.sketch_solve_k
    ):
        raise ValueError(
            "tflow.parametrisation 'sketch' needs a T-VAE with offset_sketch and sketch_solve_k > 0"
        )
    res = store.params.get("grid", {}).get("latent_res")
    if res != cfg.cg_res:
        raise ValueError(f"tflow.cg_res {cfg.cg_res} != the store's grid.latent_res {res}")


def train_tflow(
    latents_path: str | Path,
    store_path: str | Path,
    tvae_dir: str | Path,
    out: str | Path,
    params: Params,
) -> dict[str, Any]:
    """Train (or resume) the T-Flow on the train split's cached latents; val metrics."""
    with torch_threads(params.tflow.num_threads):
        return _train(latents_path, store_path, tvae_dir, out, params)


def _train(
    latents_path: str | Path,
    store_path: str | Path,
    tvae_dir: str | Path,
    out: str | Path,
    params: Params,
) -> dict[str, Any]:
    cfg, out = params.tflow, Path(out)
    store, latents = open_store(store_path), open_latents(latents_path)
    tvae = load_checked(tvae_dir, TVAE)
    _check(params, store, tvae)
    val = store.split_indices("val")
    stats = LatentStats(latents.stats["tvae_mean"], latents.stats["tvae_std"])
    basis_fn = None
    if cfg.parametrisation == "sketch":  # the pair labels and basis come with each mesh
        basis_fn = partial(latent_basis, tvae.eval(), mean=stats.mean, std=stats.std, k=cfg.pair_k)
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
    result = fit_stage(
        TFlow(cfg),
        data,
        loss_fn,
        cfg.train,
        out,
        collate_fn=collate_packs(cfg.cg_res),
    )
    if result is None:  # another DDP rank: rank 0 writes the outputs
        return {}
    stats.save(out)
    results = evaluate_meshes(result.model, tvae, stats, store, val, params)
    metrics = split_by_size(results, cfg.max_vertices)
    write_json(out / METRICS_FILE, metrics)
    shown = [results[val.index(i)] for i in plot_indices(store, val, cfg.plot_meshes)]
    write_bytes(out / PLOT_FILE, wireframe_png(shown))
    return metrics


def load_tflow(directory: str | Path) -> tuple[TFlow, LatentStats]:
    return load_checked(directory, TFlow), LatentStats.load(directory)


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
    tflow, stats = load_tflow(checkpoint)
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


def connect(
    vertices: np.ndarray,
    tflow_dir: str | Path,
    tvae_dir: str | Path,
    params: Params,
    steps: int | None = None,
    seed: int | None = None,
) -> PolyMesh:
    """A polygon mesh for a bare vertex set ``[N,3]`` already in [-0.5, 0.5]: the T-Flow
    samples a latent (c_g from the vertices' own coarse cells), the T-VAE decoder gives edges,
    face recovery gives polygons."""
    tflow, stats = load_tflow(tflow_dir)
    tvae = load_checked(tvae_dir, TVAE)
    return connect_loaded(vertices, tflow, stats, tvae, params, steps, seed)


def connect_loaded(
    vertices: np.ndarray,
    tflow: TFlow,
    stats: LatentStats,
    tvae: TVAE,
    params: Params,
    steps: int | None = None,
    seed: int | None = None,
    structure: np.ndarray | None = None,
    key: str = "connect",
) -> PolyMesh:
    """`connect` with loaded models; ``structure`` (cells at ``cg_res``) is c_g's S, by
    default the vertices' own cells (generation passes the condition's S)."""
    v = np.asarray(vertices, np.float64)
    pred = connect_edges(vertices, tflow, stats, tvae, params, steps, seed, structure, key)
    e, p = pred.edges.cpu().numpy(), pred.probs.cpu().numpy()
    return PolyMesh.from_polygons(
        v, recover_faces(v, e, p, params.topo.max_face_sides, params.topo)
    )


def connect_edges(
    vertices: np.ndarray,
    tflow: TFlow,
    stats: LatentStats,
    tvae: TVAE,
    params: Params,
    steps: int | None = None,
    seed: int | None = None,
    structure: np.ndarray | None = None,
    key: str = "connect",
    hold: tuple[np.ndarray, np.ndarray] | None = None,
) -> PairScores:
    """The decoded edges of `connect_loaded`, before face recovery; ``hold`` (editing) keeps
    the latents of a known part (`lato2.tflow.sample.sample_latent`)."""
    cfg = tflow.config
    v = np.asarray(vertices, np.float32)
    occ = None
    if cfg.cg:
        occ = structure_of(v, cfg.cg_res) if structure is None else np.asarray(structure)
    with torch_threads(params.tflow.num_threads):
        return predict_edges(
            tflow, tvae, stats, v, occ, cfg.steps if steps is None else steps, cfg.rescale,
            params.seed if seed is None else seed, key, hold,
        )  # fmt: skip


def connect_file(
    vertices_path: str | Path,
    out: str | Path,
    tflow_dir: str | Path,
    tvae_dir: str | Path,
    params: Params,
    steps: int | None = None,
    seed: int | None = None,
) -> tuple[int, int]:
    """`lato2 connect`: read a vertex set (PLY, OBJ, XYZ, NPY), normalise it into the model's
    frame, `connect` it, and write the mesh (OBJ with polygons, PLY or GLB) back in the input's
    frame. Returns (vertices, faces). Nothing is written on an error."""
    out = Path(out)
    if out.suffix.lower() not in MESH_FORMATS:
        raise ValueError(f"{out}: output must be one of {', '.join(MESH_FORMATS)}")
    pts, _ = load_points(vertices_path)
    if len(pts) < 3:
        raise ValueError(f"{vertices_path}: {len(pts)} vertices; a mesh needs at least 3")
    centre, scale = bbox_transform(pts, str(vertices_path))
    mesh = connect((pts - centre) / scale, tflow_dir, tvae_dir, params, steps, seed)
    save_mesh(out, mesh.with_vertices(mesh.vertices * scale + centre))
    return len(pts), mesh.num_faces
