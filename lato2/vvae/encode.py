"""V-VAE posterior means of stored meshes: what the latent cache keeps for the V-Flow.

The support is the store's ``coarse_coords`` (cells of points *and* of ground-truth
vertices, what the V-VAE trains on) or ``points``: only the cells of the stored points,
dilated (`lato2.data.cells.point_cells`), the support a V-Flow is given at generation, when
no vertex is known. On it the `VertexPool` codes of vertices outside S are dropped by the
encoder (`scatter_onto`), so the latent holds what a decoder on S can reproduce.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Literal

import numpy as np
import torch

from lato2.data.cells import point_cells
from lato2.data.dataset import as_tensors, collate
from lato2.data.store import SampleStore
from lato2.utils.device import to_device
from lato2.vvae.batch import TRAIN_KEYS, check_grid, model_inputs
from lato2.vvae.model import VVAE

Support = Literal["store", "points"]


@torch.no_grad()
def posterior_means(
    model: VVAE,
    store: SampleStore,
    indices: Sequence[int],
    support: Support = "store",
    dilation: int = 0,
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Per mesh at store positions ``indices``, in order: the latent cells ``int32 [C,3]``
    and the posterior mean there ``float32 [C,ch]``. One mesh at a time, so the result of a
    mesh never depends on which others share its batch; all stored points are used."""
    check_grid(store, model.fine_res, model.latent_res, model.config.vertex_pool)
    model.eval()
    device = next(model.parameters()).device
    for i in indices:
        item = store.get(int(i), keys=TRAIN_KEYS)
        if support == "points":
            item["coarse_coords"] = point_cells(item["points"], model.latent_res, dilation)
        batch = collate([as_tensors(item)])
        kwargs, _ = model_inputs(to_device(batch, device), model.fine_res)
        mu = model.encode(**kwargs).mu
        order = torch.argsort(_keys(mu.coords[:, 1:], model.latent_res))
        coords = mu.coords[order, 1:].cpu().numpy().astype(np.int32)
        yield coords, mu.feats[order].float().cpu().numpy()


def _keys(ijk: torch.Tensor, res: int) -> torch.Tensor:
    """Row-major cell keys: the cache stores cells sorted, whatever order the encoder used."""
    ijk = ijk.long()
    return (ijk[:, 0] * res + ijk[:, 1]) * res + ijk[:, 2]
