"""Stage logic of `lato2 generate` (files), `lato2 generate-split` (the `generate` DVC
stage), `lato2 eval-generate` and `lato2 evaluate` (the paper's tables).

``generate_split`` writes ``OUT/meshes/<id>.obj`` for every mesh of ``generate.split``,
``OUT/gallery.png``, ``OUT/scores.json`` (the eval-generate keys at N = 1x) and
``OUT/metrics.json`` (its `GENERATE_HEADLINE`, the DVC metrics).
``evaluate_tables`` writes one JSON of tables (and ``metrics.json`` beside it, its
`EVALUATE_HEADLINE`) with Table 1 (V-VAE reconstruction), Table 2
(generation, ours and the Poisson anchor, read from the generate stage's metrics), Table 5
(GT + T-VAE, GT + T-Flow, V-VAE + T-Flow, V-Flow + T-Flow) and the vertex-count control
(median |V - N| / N per scale and the share of meshes whose V grows with N).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from lato2.config import Params
from lato2.config.data import SYNTHETIC_ID_PREFIX
from lato2.data.store import SampleStore, open_store
from lato2.generate.evaluate import evaluate_mesh, gallery_rows, summarize
from lato2.generate.pipeline import Models, load_models
from lato2.generate.plot import gallery_png
from lato2.mesh.points import save_mesh
from lato2.tflow import evaluate as tflow_eval
from lato2.tvae import evaluate as tvae_eval
from lato2.utils.atomic import write_bytes
from lato2.utils.progress import progress
from lato2.utils.scores_file import SCORES_FILE, write_scores
from lato2.utils.threads import torch_threads
from lato2.vflow import evaluate as vflow_eval
from lato2.vflow.sample import Sampler, sampler_of
from lato2.vvae import evaluate as vvae_eval

# the Poisson anchor's scores are in the evaluate stage's headline (Table 2)
GENERATE_HEADLINE = {"cd_l1": "cd_l1", "nc": "nc"}
EVALUATE_HEADLINE = {
    "table1_vertex_f1": "table1_vvae.vertex_f1",
    "table1_cd_l1": "table1_vvae.cd_l1",
    **{
        f"table2_{row}_{k}": f"table2_generation.{row}.{k}"
        for row in ("ours", "poisson")
        for k in ("cd_l1", "nc")
    },
    **{
        f"table5_{row}_cd_l1": f"table5_pairs.{row}.cd_l1"
        for row in ("gt_tvae", "gt_tflow", "vvae_tflow", "vflow_tflow")
    },
    "count_increasing_share": "vertex_count.increasing_share",
    "ours_non_manifold_edges": "quality.ours.non_manifold_edges",
    "ours_drift_p99_excess_max": "quality.ours.drift_p99_excess_max",
}

GALLERY_FILE = "gallery.png"
log = logging.getLogger(__name__)


def chosen_meshes(store: SampleStore, split: str | None, max_meshes: int) -> list[int]:
    """The split's meshes the stages use: real ones first, then synthetic, in store order,
    the first ``max_meshes`` (0: all)."""
    idx = store.split_indices(split)
    real = [i for i in idx if not store.ids[i].startswith(SYNTHETIC_ID_PREFIX)]
    ordered = real + [i for i in idx if i not in set(real)]
    return ordered[:max_meshes] if max_meshes else ordered


def eval_generate(
    store_path: str | Path,
    out: str | Path | None,
    params: Params,
    models_dir: str | Path = "build",
    split: str | None = None,
    scale: float = 1.0,
    sampler: Sampler | None = None,
    meshes_dir: str | Path | None = None,
    gallery: str | Path | None = None,
) -> dict[str, Any]:
    """Generate every mesh of ``split`` (default ``generate.split``; "all": every mesh of the
    store, e.g. a held-out store) at N = scale x its count, score it and the Poisson anchor;
    the summary goes to ``out``, its `GENERATE_HEADLINE` to ``metrics.json`` beside it."""
    store, models = open_store(store_path), load_models(models_dir)
    split = params.generate.split if split is None else split
    sampler = sampler or sampler_of(params)
    records = []
    idx = chosen_meshes(store, None if split == "all" else split, params.generate.max_meshes)
    with torch_threads(params.generate.num_threads), progress(len(idx), desc="generate") as bar:
        for i in idx:
            r = evaluate_mesh(models, store, i, params, sampler, scale)
            if meshes_dir is not None:
                save_mesh(Path(meshes_dir) / f"{r.id}.obj", r.ours, reference=r.points)
            records.append(r)
            bar.update(1)
    metrics = summarize(records)
    if out is not None:  # and its headline beside it
        write_scores(Path(out).parent, metrics, GENERATE_HEADLINE, scores_file=Path(out).name)
    if gallery is not None:
        shown = gallery_rows(records[: params.generate.gallery_meshes])
        write_bytes(gallery, gallery_png(shown))
    return metrics


def generate_split(
    store_path: str | Path, models_dir: str | Path, out: str | Path, params: Params
) -> dict[str, Any]:
    out = Path(out)
    return eval_generate(
        store_path, out / SCORES_FILE, params, models_dir,
        meshes_dir=out / "meshes", gallery=out / GALLERY_FILE,
    )  # fmt: skip


def _surface_row(m: dict[str, Any], prefix: str = "") -> dict[str, float]:
    return {k: float(m[f"{prefix}{k}"]) for k in ("cd_l2", "cd_l1", "hd", "nc")}


def evaluate_tables(
    store_path: str | Path,
    models_dir: str | Path,
    generated: str | Path,
    out: str | Path,
    params: Params,
    report: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """The paper's tables at the default scale, on ``generate.split``; written to ``out``,
    their `EVALUATE_HEADLINE` to ``metrics.json`` beside it."""
    say = report or log.info
    store, models = open_store(store_path), load_models(models_dir)
    tm = models.topology
    idx = chosen_meshes(store, params.generate.split, params.generate.max_meshes)
    gen = json.loads((Path(generated) / SCORES_FILE).read_text())
    if [m["id"] for m in gen["per_mesh"]] != [store.ids[i] for i in idx]:
        raise ValueError(f"{generated}: generated for other meshes than generate.* selects now")
    tables: dict[str, Any] = {"split": params.generate.split, "num_meshes": len(idx)}
    with torch_threads(params.generate.num_threads):
        v = vvae_eval.mean_scores(vvae_eval.evaluate_meshes(models.vertex.vae, store, idx))
        tables["table1_vvae"] = {k: float(v[k]) for k in ("cd_l1", "hd", "vertex_f1")}
        say("table 1 (V-VAE) done")
        tables["table2_generation"] = {
            "ours": _surface_row(gen),
            "poisson": _surface_row(gen, "poisson_"),
        }
        tables["quality"] = gen["quality"]  # each output's report, beside the truth's and Poisson's
        rows: dict[str, dict[str, float]] = {}
        rows["gt_tvae"] = _surface_row(
            tvae_eval.mean_scores(tvae_eval.evaluate_meshes(tm.vae, store, idx, params))
        )
        for name, vvae in (("gt_tflow", None), ("vvae_tflow", models.vertex.vae)):
            res = tflow_eval.evaluate_meshes(
                tm.flow, tm.vae, tm.stats, store, idx, params, vvae=vvae
            )
            rows[name] = _surface_row(tvae_eval.mean_scores(res))
            say(f"table 5 row {name} done")
        rows["vflow_tflow"] = _surface_row(gen)
        tables["table5_pairs"] = rows
        tables["vertex_count"] = count_control(models, store, idx, params, gen)
    write_scores(Path(out).parent, tables, EVALUATE_HEADLINE, scores_file=Path(out).name)
    return tables


def count_control(
    models: Models, store: SampleStore, idx: list[int], params: Params, gen: dict[str, Any]
) -> dict[str, Any]:
    """Median |V - N| / N per scale (V-Flow + V-VAE vertices; 1x from the generate stage)
    and the share of meshes whose V strictly grows with N over all scales."""
    sampler = sampler_of(params)
    counts: dict[float, list[int]] = {}
    out: dict[str, Any] = {}
    for s in params.generate.count_scales:
        if s == 1.0:
            got = [int(m["generated"]) for m in gen["per_mesh"]]
            req = [int(m["requested"]) for m in gen["per_mesh"]]
        else:
            res = vflow_eval.evaluate_meshes(models.vertex, store, idx, sampler, s)
            got, req = [int(r["generated"]) for r in res], [int(r["requested"]) for r in res]
        counts[s] = got
        err = np.abs(np.asarray(got) - np.asarray(req)) / np.asarray(req)
        out[f"rel_err_median_x{s:g}"] = float(np.median(err))
    grid = np.asarray([counts[s] for s in params.generate.count_scales])  # [S, M]
    out["increasing_share"] = float((np.diff(grid, axis=0) > 0).all(axis=0).mean())
    return out
