"""T-Flow training data: meshes packed under a token budget, and padded batches.

A batch item is a *pack*: meshes of similar size whose padded batch (pack size x largest
mesh) holds at most ``token_budget`` tokens. Packs are formed once, deterministically, from
the meshes sorted by vertex count, so a 40-vertex mesh trains beside 39 others like it and
a 1000-vertex one alone, and every step costs about the same. The trainer's sampler then
shuffles the packs (seeded, resumable, split over DDP ranks).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import Dataset

from lato2.config.data import SYNTHETIC_ID_PREFIX
from lato2.data.latents import LatentStore
from lato2.data.store import SampleStore
from lato2.tflow.occupancy import occupancy_grid


def make_packs(sizes: Sequence[int], budget: int, min_packs: int = 1) -> list[list[int]]:
    """Greedy packs of positions into ``sizes``: sorted by size (ties by position), a pack
    grows while ``len(pack) * max size`` stays within ``budget``. Packs are then halved,
    largest first, until there are ``min_packs`` (a global batch needs that many items)."""
    order = sorted(range(len(sizes)), key=lambda i: (sizes[i], i))
    packs: list[list[int]] = []
    for i in order:
        if packs and (len(packs[-1]) + 1) * sizes[i] <= budget:
            packs[-1].append(i)
        else:
            packs.append([i])
    while len(packs) < min_packs and any(len(p) > 1 for p in packs):
        k = max(range(len(packs)), key=lambda j: (len(packs[j]), -j))
        p = packs.pop(k)
        packs[k:k] = [p[: len(p) // 2], p[len(p) // 2 :]]
    return packs


@dataclass(frozen=True)
class FlowMesh:
    """One mesh as the T-Flow sees it: vertices, normalised latent, coarse occupancy."""

    id: str
    vertices: np.ndarray  # [N,3] float32 in [-0.5, 0.5]
    z: np.ndarray  # [N,L] float32, normalised with the train-split stats
    occupancy: np.ndarray  # [C,3] int cells of the structure S at grid.latent_res


def flow_mesh(store: SampleStore, latents: LatentStore, i: int) -> FlowMesh:
    """Store position ``i`` (the latent store holds the same ids)."""
    item = store.get(i, keys=("vertices", "coarse_coords"))
    lat = latents.get(latents.position(item["id"]), keys=("tfeats",))
    z = latents.normalize(np.asarray(lat["tfeats"], np.float32), "tvae").astype(np.float32)
    if len(z) != len(item["vertices"]):
        raise ValueError(
            f"{item['id']}: {len(z)} cached latents for {len(item['vertices'])} vertices"
        )
    return FlowMesh(item["id"], np.asarray(item["vertices"], np.float32), z, item["coarse_coords"])


class PackDataset(Dataset):
    """Packs of train-split meshes with 2..max_vertices vertices and a cached T-VAE latent."""

    def __init__(
        self,
        store: SampleStore,
        latents: LatentStore,
        max_vertices: int,
        token_budget: int,
        use_synthetic: bool,
        min_packs: int = 1,
    ) -> None:
        self.store, self.latents = store, latents
        keep, self.skipped = [], 0
        for i in store.indices("train").tolist():
            mesh_id = store.ids[i]
            if not use_synthetic and mesh_id.startswith(SYNTHETIC_ID_PREFIX):
                continue
            entry = latents.entry(latents.position(mesh_id))
            n = int(entry["num_vertices"])
            if n > max_vertices or not entry["has_tvae"]:
                self.skipped += 1
            elif n >= 2:
                keep.append((i, n))
        if not keep:
            raise ValueError(f"{store.path}: no train meshes with 2..{max_vertices} vertices")
        packs = make_packs([n for _, n in keep], token_budget, min_packs)
        self.packs = [[keep[j][0] for j in p] for p in packs]

    def __len__(self) -> int:
        return len(self.packs)

    def __getitem__(self, k: int) -> list[FlowMesh]:
        return [flow_mesh(self.store, self.latents, i) for i in self.packs[k]]


@dataclass
class FlowBatch:
    ids: list[str]
    coords: Tensor  # [B,N,3]
    valid: Tensor  # [B,N] bool
    z: Tensor  # [B,N,L] (0 on padding)
    occupancy: Tensor  # [B,1,R,R,R]

    def to(self, device: torch.device | str) -> FlowBatch:
        return FlowBatch(
            self.ids,
            self.coords.to(device),
            self.valid.to(device),
            self.z.to(device),
            self.occupancy.to(device),
        )


def collate_flow(meshes: Sequence[FlowMesh], res: int) -> FlowBatch:
    """Pad meshes into one batch; ``res`` is the occupancy grid (grid.latent_res)."""
    if not meshes:
        raise ValueError("cannot collate an empty list of meshes")
    n, dim = max(len(m.vertices) for m in meshes), meshes[0].z.shape[1]
    coords = torch.zeros(len(meshes), n, 3)
    valid = torch.zeros(len(meshes), n, dtype=torch.bool)
    z = torch.zeros(len(meshes), n, dim)
    for b, m in enumerate(meshes):
        k = len(m.vertices)
        coords[b, :k] = torch.from_numpy(m.vertices)
        valid[b, :k] = True
        z[b, :k] = torch.from_numpy(m.z)
    occ = occupancy_grid(
        [torch.as_tensor(np.asarray(m.occupancy), dtype=torch.long) for m in meshes], res
    )
    return FlowBatch([m.id for m in meshes], coords, valid, z, occ)


def collate_packs(res: int) -> Any:
    """The trainer's collate: a local batch of packs becomes one padded `FlowBatch`."""

    def collate(packs: list[list[FlowMesh]]) -> FlowBatch:
        return collate_flow([m for p in packs for m in p], res)

    return collate
