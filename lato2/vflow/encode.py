"""V-VAE posterior means on the structure S of the stored points: the V-Flow's targets.

`lato2.vvae.encode` (the latent cache) encodes on the store's ``coarse_coords``, which include
cells reached only by a ground-truth vertex; at generation those cells are unknown (S comes
from the condition cloud), so the flow's targets are re-encoded here on `point_structure` of
all the stored points, the support the flow will be given. Vertex codes of the `VertexPool`
sketch that land outside S are dropped by the encoder (`scatter_onto`), so the latent holds
what a decoder on S can reproduce.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np
import torch

from lato2.data.dataset import as_tensors, collate
from lato2.data.store import SampleStore
from lato2.train import to_device
from lato2.vflow.structure import point_structure
from lato2.vvae.batch import TRAIN_KEYS, check_grid, model_inputs
from lato2.vvae.model import VVAE


@torch.no_grad()
def structure_latents(
    model: VVAE, store: SampleStore, indices: Sequence[int], dilation: int = 0
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Per mesh at ``indices``, in order: the cells of S ``int32 [C,3]`` (sorted row-major)
    and the posterior mean there ``float32 [C,ch]``. One mesh at a time (no batch effects)."""
    check_grid(store, model.fine_res, model.latent_res, model.config.vertex_pool)
    model.eval()
    device = next(model.parameters()).device
    for i in indices:
        item = store.get(int(i), keys=TRAIN_KEYS)
        cells = point_structure(np.asarray(item["points"]), model.latent_res, dilation)
        item["coarse_coords"] = cells
        kwargs, _ = model_inputs(to_device(collate([as_tensors(item)]), device), model.fine_res)
        mu = model.encode(**kwargs).mu
        keys = (mu.coords[:, 1].long() * model.latent_res + mu.coords[:, 2]) * model.latent_res
        order = torch.argsort(keys + mu.coords[:, 3])
        yield mu.coords[order, 1:].cpu().numpy().astype(np.int32), mu.feats[order].float().cpu().numpy()
