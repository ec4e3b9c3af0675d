"""How well the T-VAE decoder survives an inexact latent: decode ``mu + sigma * std * eps``.

The decoder has only seen clean posterior means (near-deterministic posterior), while a flow's
sample is never exact. Before blaming a flow, measure how edge F1 falls with ``sigma``: ``std``
is the per-channel std of the means over the evaluated meshes (the scale the flow works in),
and ``eps`` is seeded per mesh id, so a run is reproducible.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from lato2.config import Params
from lato2.data.store import SampleStore
from lato2.flow import generator_for, noise_like
from lato2.tvae.batch import collate_meshes
from lato2.tvae.evaluate import EVAL_KEYS, MeshResult, score_edges
from lato2.tvae.model import TVAE


@torch.no_grad()
def noisy_latent_scores(
    model: TVAE,
    store: SampleStore,
    indices: Sequence[int],
    params: Params,
    sigma: float,
) -> list[MeshResult]:
    """Scores of each mesh decoded from its posterior mean plus ``sigma`` latent stds of noise."""
    model.eval()
    items = [store.get(int(i), keys=EVAL_KEYS) for i in indices]
    mus = []
    for it in items:
        batch = collate_meshes([(it["vertices"], it["edges"])])
        mus.append(model.encode(batch)[0][0])
    std = torch.cat(mus).std(0)
    out = []
    for it, mu in zip(items, mus, strict=True):
        eps = noise_like(mu.shape, generator_for(params.seed, "latent-noise", it["id"]))
        z = mu + sigma * std * eps
        pred = model.decode_edges(np.asarray(it["vertices"]), z, true_edges=it["edges"])
        out.append(score_edges(pred, it, params, model.config.recover_max_degree))
    return out
