"""T-VAE posterior means of stored meshes: what the latent cache keeps for the T-Flow."""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np
import torch

from lato2.data.store import SampleStore
from lato2.tvae.batch import collate_meshes
from lato2.tvae.model import TVAE


@torch.no_grad()
def posterior_means(
    model: TVAE, store: SampleStore, indices: Sequence[int]
) -> Iterator[np.ndarray]:
    """Per mesh at store positions ``indices``, in order: the posterior mean ``float32
    [V,d]`` in the store's vertex order, offset sketch included (it is part of the mean the
    decoder was trained on). One mesh at a time."""
    if model.config.deterministic:
        raise ValueError("a deterministic T-VAE has no latent to cache")
    model.eval()
    device = next(model.parameters()).device
    for i in indices:
        item = store.get(int(i), keys=("vertices", "edges"))
        batch = collate_meshes([(item["vertices"], item["edges"])]).to(device)
        mu, _ = model.encode(batch)
        yield mu[0].float().cpu().numpy()
