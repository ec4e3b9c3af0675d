"""From sample-store items to V-VAE inputs: which arrays to read, which meshes to train on,
and how a collated batch becomes the model's arguments plus its `VertexTargets`."""

from __future__ import annotations

from typing import Any

import torch
from torch.utils.data import Dataset, Subset

from lato2.config.data import SYNTHETIC_ID_PREFIX
from lato2.data.dataset import MeshDataset
from lato2.data.store import SampleStore
from lato2.models.vvae_targets import VertexTargets

TRAIN_KEYS = ("points", "normals", "vdf", "fine_coords", "fine_offsets", "coarse_coords")
EVAL_KEYS = (*TRAIN_KEYS, "vertices")


def check_grid(store: SampleStore, fine_res: int, latent_res: int) -> None:
    """A store sampled on another grid would give silently wrong targets: refuse it."""
    grid = store.params.get("grid", {})
    have = (grid.get("fine_res"), grid.get("latent_res"))
    if have != (fine_res, latent_res):
        raise ValueError(
            f"{store.path} was sampled with grid fine_res/latent_res {have}, but the model uses "
            f"{(fine_res, latent_res)}; resample the store or change grid params"
        )


def train_dataset(store: SampleStore, use_synthetic: bool) -> Dataset:
    """The train split, without ``synth-*`` meshes when ``use_synthetic`` is off."""
    ds = MeshDataset(store, split="train", keys=TRAIN_KEYS)
    keep = [
        j
        for j, i in enumerate(ds.index)
        if use_synthetic or not store.ids[int(i)].startswith(SYNTHETIC_ID_PREFIX)
    ]
    if not keep:
        raise ValueError(
            f"{store.path}: no training meshes (use_synthetic={use_synthetic}); "
            "the train split is empty or holds only synthetic meshes"
        )
    return Subset(ds, keep)


def model_inputs(batch: dict[str, Any], fine_res: int) -> tuple[dict[str, Any], VertexTargets]:
    """Keyword arguments of `VVAE.forward` (without ``targets``) and the batch's targets."""
    targets = VertexTargets(
        batch["fine_coords"], batch["fine_coords_batch"], batch["fine_offsets"], fine_res
    )
    support = torch.cat([batch["coarse_coords_batch"][:, None], batch["coarse_coords"].long()], 1)
    kwargs = {
        "points": batch["points"],
        "normals": batch["normals"],
        "vdf": batch["vdf"],
        "points_batch": batch["points_batch"],
        "batch_size": len(batch["id"]),
        "support": support,
    }
    return kwargs, targets
