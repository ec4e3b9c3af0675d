"""Per-mesh scores of a trained V-VAE or T-VAE on any sample store, worst first.

The stages and `lato2 eval-*` report means. This shows where a mean comes from: which meshes
fail, and how that tracks their size. Usage:

    .venv/bin/python scripts/per_mesh_scores.py vvae build/vvae STORE [--split val|all]
    .venv/bin/python scripts/per_mesh_scores.py tvae build/tvae STORE [--split val|all]

For a store of meshes that the pipeline never saw: `lato2 ingest --src DIR --out ING &&
lato2 sample --src ING --out STORE` (every mesh lands in some split; use `--split all`).
"""

from __future__ import annotations

import argparse

import numpy as np

from lato2.config import load_params
from lato2.data.store import open_store
from lato2.nn.io import load_model
from lato2.tvae import evaluate as tvae_eval
from lato2.tvae.stage import load_tvae
from lato2.utils.threads import torch_threads
from lato2.vvae import evaluate as vvae_eval


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model", choices=["vvae", "tvae"])
    ap.add_argument("checkpoint")
    ap.add_argument("store")
    ap.add_argument("--split", default="all")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    store = open_store(a.store)
    idx = list(range(len(store))) if a.split == "all" else store.indices(a.split).tolist()
    with torch_threads(a.threads):
        if a.model == "vvae":
            res = vvae_eval.evaluate_meshes(load_model(a.checkpoint, "model"), store, idx)
            key, size = "vertex_f1", {r.id: len(r.gt_cells) for r in res}
            cols = ("vertex_precision", "vertex_recall", "vertex_f1", "cd_l1")
        else:
            params = load_params(a.params)
            res = tvae_eval.evaluate_meshes(load_tvae(a.checkpoint), store, idx, params)
            key, size = "edge_f1", {r.id: len(r.vertices) for r in res}
            cols = ("edge_precision", "edge_recall", "edge_f1", "face_f1")
    print(f"{'mesh':40s} {'size':>6s} " + " ".join(f"{c:>16s}" for c in cols))
    for r in sorted(res, key=lambda r: r.scores[key]):
        print(f"{r.id[:40]:40s} {size[r.id]:6d} " + " ".join(f"{r.scores[c]:16.3f}" for c in cols))
    means = {c: float(np.mean([r.scores[c] for r in res])) for c in cols}
    print(
        f"{'mean of ' + str(len(res)):40s} {'':6s} " + " ".join(f"{means[c]:16.3f}" for c in cols)
    )


if __name__ == "__main__":
    main()
