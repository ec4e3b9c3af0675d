"""V-Flow training data: per train mesh, its cached V-VAE latent on S (normalised), its
clustered vertex count N and its stored surface points + normals (the condition pool).

The latent cache must have been built on the point structure (``latents.vvae_support:
points``): a cache on the store's ``coarse_coords`` would teach the flow cells that no
condition reveals at generation (lato2/vflow/structure.py). The condition subset and its
noise are drawn per step in the loss (`lato2.vflow.loss`), not here.

The condition pool is the stored points of the ``face_area`` mode only (`condition_pool`):
the store's other modes sample faces uniformly (dense where the tessellation is fine) or lie
on the ground-truth edges, which a user's scan never reveals; S still comes from all stored
points (at the latent grid the occupied cells of any dense surface sample agree).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import Dataset

from lato2.config.data import SYNTHETIC_ID_PREFIX
from lato2.data.latents import LatentStore
from lato2.data.store import SampleStore
from lato2.data.vdf import CONDITION_MODE
from lato2.sparse import SparseTensor


def check_support(latents: LatentStore) -> None:
    """Refuse a cache encoded on the store's support (ground-truth vertex cells)."""
    support = latents.attrs.get("vvae_support", "store")
    if support != "points":
        raise ValueError(
            f"{latents.path}: V-VAE latents on the {support!r} support; the V-Flow needs them "
            "on the point structure S (rerun cache-latents with latents.vvae_support: points)"
        )


@dataclass(frozen=True)
class VFlowMesh:
    id: str
    cells: np.ndarray  # [C,3] int cells of S at latent_res
    z: np.ndarray  # [C,ch] float32, normalised with the train-split stats
    num_vertices: int
    points: np.ndarray  # [P,3] float32 condition pool (`condition_pool`)
    normals: np.ndarray  # [P,3] float32


def condition_pool(item: dict) -> tuple[np.ndarray, np.ndarray]:
    """The points and normals of a store item that a condition may be drawn from."""
    keep = np.asarray(item["mode"]) == CONDITION_MODE
    if not keep.any():  # a store without area-weighted points: all of them
        keep[:] = True
    pts, nrm = np.asarray(item["points"], np.float32), np.asarray(item["normals"], np.float32)
    return pts[keep], nrm[keep]


def vflow_mesh(store: SampleStore, latents: LatentStore, i: int) -> VFlowMesh:
    """Store position ``i`` (the latent store holds the same ids)."""
    item = store.get(i, keys=("points", "normals", "mode"))
    pts, nrm = condition_pool(item)
    lat = latents.get(latents.position(item["id"]), keys=("coords", "feats"))
    z = latents.normalize(np.asarray(lat["feats"], np.float32), "vvae").astype(np.float32)
    return VFlowMesh(
        item["id"],
        np.asarray(lat["coords"]),
        z,
        int(lat["num_vertices"]),
        pts,
        nrm,
    )


class VFlowDataset(Dataset):
    """Train-split meshes with a V-VAE latent of at most ``max_cells`` cells."""

    def __init__(
        self, store: SampleStore, latents: LatentStore, max_cells: int, use_synthetic: bool
    ) -> None:
        check_support(latents)
        self.store, self.latents = store, latents
        self.index, self.skipped = [], 0
        for i in store.indices("train").tolist():
            mesh_id = store.ids[i]
            if not use_synthetic and mesh_id.startswith(SYNTHETIC_ID_PREFIX):
                continue
            entry = latents.entry(latents.position(mesh_id))
            if not entry["has_vvae"] or int(entry["num_cells"]) > max_cells:
                self.skipped += 1
            else:
                self.index.append(i)
        if not self.index:
            raise ValueError(f"{store.path}: no train meshes with a V-VAE latent of <= {max_cells}")

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, k: int) -> VFlowMesh:
        return vflow_mesh(self.store, self.latents, self.index[k])


@dataclass
class VFlowBatch:
    ids: list[str]
    z: SparseTensor  # normalised latents on S
    num_vertices: Tensor  # [B] int64
    points: Tensor  # [B,P,3] (padding rows repeat the first point)
    normals: Tensor  # [B,P,3]
    counts: Tensor  # [B] real points per mesh

    def to(self, device: torch.device | str) -> VFlowBatch:
        return VFlowBatch(
            self.ids,
            self.z.to(device),
            self.num_vertices.to(device),
            self.points.to(device),
            self.normals.to(device),
            self.counts.to(device),
        )


def collate_vflow(meshes: Sequence[VFlowMesh], res: int) -> VFlowBatch:
    """Meshes into one batch; ``res`` is the latent grid (grid.latent_res)."""
    if not meshes:
        raise ValueError("cannot collate an empty list of meshes")
    z = SparseTensor.from_list(
        [torch.from_numpy(np.asarray(m.cells, np.int64)) for m in meshes],
        [torch.from_numpy(m.z) for m in meshes],
        res,
    )
    p = max(len(m.points) for m in meshes)
    pts, nrm = torch.zeros(len(meshes), p, 3), torch.zeros(len(meshes), p, 3)
    for b, m in enumerate(meshes):
        k = len(m.points)
        pts[b, :k], nrm[b, :k] = torch.from_numpy(m.points), torch.from_numpy(m.normals)
        pts[b, k:], nrm[b, k:] = pts[b, :1], nrm[b, :1]
    counts = torch.tensor([len(m.points) for m in meshes])
    nv = torch.tensor([m.num_vertices for m in meshes])
    return VFlowBatch([m.id for m in meshes], z, nv, pts, nrm, counts)
