"""From sample-store items to V-VAE inputs: which arrays to read, which meshes to train on,
and how a collated batch becomes the model's arguments plus its `VertexTargets`."""

from __future__ import annotations

from typing import Any

import torch
from torch.utils.data import Dataset, Subset

from lato2.config.data import SYNTHETIC_ID_PREFIX
from lato2.data.dataset import MeshDataset
from lato2.data.store import SampleStore
from lato2.vvae.targets import VertexTargets

TRAIN_KEYS = (
    "points",
    "normals",
    "vdf",
    "mode",
    "fine_coords",
    "fine_offsets",
    "coarse_coords",
)
POINT_ARRAYS = ("points", "normals", "vdf", "mode")
EVAL_KEYS = (*TRAIN_KEYS, "vertices")


def check_grid(store: SampleStore, fine_res: int, latent_res: int, raw_vdf: bool = False) -> None:
    """A store sampled on another grid would give silently wrong targets, and one with unit
    VDF vectors wrong vertex positions for a ``raw_vdf`` model (`VertexPool`): refuse it."""
    grid = store.params.get("grid", {})
    have = (grid.get("fine_res"), grid.get("latent_res"))
    if have != (fine_res, latent_res):
        raise ValueError(
            f"{store.path} was sampled with grid fine_res/latent_res {have}, but the model uses "
            f"{(fine_res, latent_res)}; resample the store or change grid params"
        )
    if raw_vdf and store.params.get("sample", {}).get("normalize_vdf", False):
        raise ValueError(
            f"{store.path} holds unit VDF vectors (sample.normalize_vdf: true), but the model's "
            "vvae.vertex_pool reads the vertices p + d of a raw VDF; resample the store with "
            "sample.normalize_vdf: false or turn vvae.vertex_pool off"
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
        "vdf_mode": batch["mode"],
        "points_batch": batch["points_batch"],
        "batch_size": len(batch["id"]),
        "support": support,
    }
    return kwargs, targets


def subsample_points(batch: dict[str, Any], per_mesh: int) -> dict[str, Any]:
    """Keep ``per_mesh`` random points of every mesh (all of a mesh with fewer).

    Draws from torch's global RNG, which the trainer seeds and checkpoints, so a run and its
    resume see the same subsets; a fresh subset each step is cheap augmentation and makes
    the encoder's fine-grid work smaller. ``per_mesh == 0`` keeps every point."""
    if per_mesh < 0:
        raise ValueError(f"per_mesh must be >= 0, got {per_mesh}")
    owner = batch["points_batch"]
    if per_mesh == 0 or owner.numel() == 0:
        return batch
    # a random score per point; keep the per_mesh smallest scores of each mesh
    score = torch.rand(owner.shape[0], device=owner.device)
    order = torch.argsort(owner.to(score.dtype) * 2.0 + score)  # mesh-major, random within
    counts = torch.bincount(owner, minlength=int(owner.max()) + 1)
    starts = torch.cumsum(counts, 0) - counts
    rank = torch.arange(owner.shape[0], device=owner.device) - starts[owner[order]]
    pick = torch.sort(order[rank < per_mesh]).values
    out = dict(batch)
    for key in POINT_ARRAYS:
        out[key] = batch[key][pick]
    out["points_batch"] = owner[pick]
    return out
