"""The V-Flow through the V-VAE decoder (issue 13's overfit test): a V-Flow overfit on one
mesh's latent samples a latent that an overfit V-VAE decodes to that mesh's vertices.

The V-Flow's own overfit test (`test_vflow.py`) checks the latent error only; this one
checks what a user gets, the decoded vertices, on the support the flow samples on at
generation (the occupied cells of the mesh's points, `latents.vvae_support: points`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from test_vflow import overfit
from test_vvae import FINE, LATENT, _batch, _model, _store, _train_steps

from lato2.config.vflow import VFlowConfig
from lato2.data import open_store
from lato2.data.latent_stats import LatentStats
from lato2.sparse import SparseTensor
from lato2.tvae.stage import torch_threads
from lato2.vflow.data import VFlowBatch, condition_pool
from lato2.vflow.model import VFlow
from lato2.vflow.sample import sample_latent
from lato2.vvae.encode import posterior_means
from lato2.vvae.evaluate import score_mesh
from lato2.vvae.model import decoded_vertices

FLOW = dict(width=64, heads=2, depth=2, latent_res=LATENT, cond_points=64, cond_tokens=8,
            cond_group=8, cond_width=16, fourier_width=12, pos_width=12, cond_dropout=0.0)  # fmt: skip


@pytest.mark.slow
def test_an_overfit_flows_sample_decodes_to_the_meshs_vertices(tmp_path: Path) -> None:
    store_dir = _store(tmp_path, ("oded_fish_control_mesh",))
    vvae = _model(kl_weight=0.0, latent_channels=16)  # 128: the tiny flow learns too slowly
    _train_steps(vvae, _batch(store_dir, 1), 250, 3e-3)
    vvae.eval()
    store = open_store(store_dir)
    ((cells, feats),) = list(posterior_means(vvae, store, [0], "points"))
    item = store.get(0, keys=["vertices", "points", "normals", "mode"])
    gt = np.asarray(item["vertices"], np.float64)

    def decode(z: SparseTensor) -> dict:
        with torch.no_grad():
            ((fine, pos),) = decoded_vertices(vvae.decode(z), FINE)
        return score_mesh(fine, pos, gt, FINE)

    coords = torch.zeros(len(cells), 4, dtype=torch.long)
    coords[:, 1:] = torch.as_tensor(cells, dtype=torch.long)
    clean = SparseTensor(coords, torch.as_tensor(feats), LATENT, 1)
    assert decode(clean)["vertex_f1"] >= 0.95  # the decoder itself, on this support

    stats = LatentStats(feats.mean(0), feats.std(0) + 1e-6)
    x = SparseTensor(coords, torch.as_tensor((feats - stats.mean) / stats.std), LATENT, 1)
    pts, nrm = condition_pool(item)
    pts_t, nrm_t = torch.as_tensor(pts[None]), torch.as_tensor(nrm[None])
    n = len(gt)
    batch = VFlowBatch(["a"], x, torch.tensor([n]), pts_t, nrm_t, torch.tensor([len(pts)]))
    torch.manual_seed(0)
    flow = VFlow(VFlowConfig(**FLOW, latent_channels=feats.shape[1]))
    with torch_threads(1):
        losses = overfit(flow, batch, 800)
    assert np.mean(losses[-50:]) < 0.2 * np.mean(losses[:10])
    z = sample_latent(flow, stats, cells, pts, nrm, n, 24, 0.0, 0, "a")
    s = decode(z)
    assert s["vertex_f1"] >= 0.95, s
