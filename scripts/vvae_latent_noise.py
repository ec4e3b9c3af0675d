"""V-VAE decoder robustness to latent error (issue 13): vertex F1 when decoding
``z + sigma * std * eps`` on the point-only structure S, at a few sigma.

A flow's sample is never exact; if a small sigma already breaks decoding the V-VAE needs
fixing before the V-Flow is blamed. ``std`` is the train-split per-channel std of the latent
cache (``--latents``). Also prints sigma=0 on the store's support (coarse_coords) for the cost
of dropping the vertex-only cells.

    python scripts/vvae_latent_noise.py --vvae build/vvae --store build/samples \
        --latents build/latents --split val --sigmas 0,0.1,0.3,0.5,1
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from lato2.data.latents import open_latents
from lato2.data.store import open_store
from lato2.nn.io import load_checked
from lato2.vflow.data import condition_pool
from lato2.vflow.sample import decode_latent, on_cells
from lato2.vvae import encode as vvae_encode
from lato2.vvae.evaluate import score_mesh
from lato2.vvae.model import VVAE


def decode_f1(model: VVAE, cells: np.ndarray, z: np.ndarray, item: dict) -> float:
    """Vertex F1 of ``z`` on ``cells``; a ``decoder_points`` V-VAE reads the item's
    condition points, as at generation."""
    st = on_cells(cells, torch.from_numpy(z).float(), model.latent_res)
    with torch.no_grad():
        out = decode_latent(model, st, None, *condition_pool(item))
    gt = np.asarray(item["vertices"], np.float64)
    return score_mesh(out[0], out[1], gt, model.fine_res)["vertex_f1"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--vvae", default="build/vvae")
    ap.add_argument("--store", default="build/samples")
    ap.add_argument("--latents", default="build/latents")
    ap.add_argument("--split", default="val")
    ap.add_argument("--sigmas", default="0,0.1,0.3,0.5,1")
    ap.add_argument("--dilation", type=int, default=0)
    a = ap.parse_args()
    torch.set_num_threads(1)
    model, store = load_checked(a.vvae, VVAE), open_store(a.store)
    std = np.asarray(open_latents(a.latents).stats["vvae_std"], np.float32)
    idx = store.split_indices(a.split)
    sigmas = [float(s) for s in a.sigmas.split(",")]
    scores: dict[str, list[float]] = {f"{s}": [] for s in sigmas}
    scores["store_support"] = []
    sizes = []
    store_lat = vvae_encode.posterior_means(model, store, idx)
    for i, (cells, z), (scells, sz) in zip(
        idx,
        vvae_encode.posterior_means(model, store, idx, "points", a.dilation),
        store_lat,
        strict=True,
    ):
        item = store.get(int(i), keys=("vertices", "points", "normals", "mode"))
        sizes.append((len(cells), len(scells)))
        scores["store_support"].append(decode_f1(model, scells, sz, item))
        g = torch.Generator().manual_seed(int(i))
        eps = torch.randn(z.shape, generator=g).numpy()
        for s in sigmas:
            scores[f"{s}"].append(decode_f1(model, cells, z + s * std * eps, item))
    out = {k: float(np.mean(v)) for k, v in scores.items()}
    out["num_meshes"] = len(idx)
    out["mean_cells_points"] = float(np.mean([s[0] for s in sizes]))
    out["mean_cells_store"] = float(np.mean([s[1] for s in sizes]))
    print(json.dumps(out, indent=1, sort_keys=True))


if __name__ == "__main__":
    main()
