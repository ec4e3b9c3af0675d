"""T-Flow training data: meshes packed under a token budget, and padded batches.

A batch item is a *pack*: meshes of similar size whose padded batch (pack size x largest
mesh) holds at most ``token_budget`` tokens. Packs are formed once, deterministically, from
the meshes sorted by vertex count, so a 40-vertex mesh trains beside 39 others like it and
a 1000-vertex one alone, and every step costs about the same. The trainer's sampler then
shuffles the packs (seeded, resumable, split over DDP ranks).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor
from torch.utils.data import Dataset

from lato2.config.data import SYNTHETIC_ID_PREFIX
from lato2.data.latents import LatentStore
from lato2.data.store import SampleStore
from lato2.tflow.basis import LatentBasis, neighbour_labels, pad_bases
from lato2.tflow.occupancy import occupancy_grid

BasisFn = Callable[[Tensor, Tensor], LatentBasis]  # (coords [B,N,3], valid [B,N]) -> basis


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
    # [E,2] the true edges: the sketch parametrisation's pair labels
    edges: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    # sketch parametrisation: this mesh's basis (B = 1) and its candidates' labels [1,N,K]
    basis: LatentBasis | None = None
    labels: Tensor | None = None


def with_basis(mesh: FlowMesh, basis_fn: BasisFn) -> FlowMesh:
    """``mesh`` with its `LatentBasis` and pair labels, computed from its vertices alone."""
    coords = torch.from_numpy(mesh.vertices)[None]
    basis = basis_fn(coords, torch.ones(coords.shape[:2], dtype=torch.bool))
    labels = neighbour_labels(basis.nbr, basis.ok, [mesh.edges])
    return replace(mesh, basis=basis, labels=labels)


def flow_mesh(store: SampleStore, latents: LatentStore, i: int) -> FlowMesh:
    """Store position ``i`` (the latent store holds the same ids)."""
    item = store.get(i, keys=("vertices", "coarse_coords", "edges"))
    lat = latents.get(latents.position(item["id"]), keys=("tfeats",))
    z = latents.normalize(np.asarray(lat["tfeats"], np.float32), "tvae").astype(np.float32)
    if len(z) != len(item["vertices"]):
        raise ValueError(
            f"{item['id']}: {len(z)} cached latents for {len(item['vertices'])} vertices"
        )
    v = np.asarray(item["vertices"], np.float32)
    return FlowMesh(item["id"], v, z, item["coarse_coords"], np.asarray(item["edges"]))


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
        basis_fn: BasisFn | None = None,
    ) -> None:
        self.store, self.latents, self.basis_fn = store, latents, basis_fn
        self._bases: dict[int, tuple[LatentBasis, Tensor]] = {}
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
        return [self._mesh(i) for i in self.packs[k]]

    def _mesh(self, i: int) -> FlowMesh:
        """The mesh at store position ``i``; its basis (a pure function of the vertices and
        the frozen T-VAE) is computed once and kept: recomputing it cost about as much as
        the training step itself."""
        mesh = flow_mesh(self.store, self.latents, i)
        if self.basis_fn is None:
            return mesh
        if i not in self._bases:
            m = with_basis(mesh, self.basis_fn)
            assert m.basis is not None and m.labels is not None
            self._bases[i] = (m.basis, m.labels)
        basis, labels = self._bases[i]
        return replace(mesh, basis=basis, labels=labels)


@dataclass
class FlowBatch:
    ids: list[str]
    coords: Tensor  # [B,N,3]
    valid: Tensor  # [B,N] bool
    z: Tensor  # [B,N,L] (0 on padding)
    occupancy: Tensor  # [B,1,R,R,R]
    basis: LatentBasis | None = None  # sketch parametrisation only
    labels: Tensor | None = None  # [B,N,K] true-neighbour indicator of basis.nbr

    def to(self, device: torch.device | str) -> FlowBatch:
        return FlowBatch(
            self.ids,
            self.coords.to(device),
            self.valid.to(device),
            self.z.to(device),
            self.occupancy.to(device),
            None if self.basis is None else self.basis.to(device),
            None if self.labels is None else self.labels.to(device),
        )


def collate_flow(meshes: Sequence[FlowMesh], res: int) -> FlowBatch:
    """Pad meshes into one batch; ``res`` is the occupancy grid (grid.latent_res). Meshes
    with a basis (`with_basis`, all or none) give the batch's basis and pair labels."""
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
    has = [m.basis is not None and m.labels is not None for m in meshes]
    if any(has) and not all(has):
        raise ValueError("either every mesh of a batch has a basis or none has")
    basis = labels = None
    if all(has):
        basis = pad_bases([m.basis for m in meshes], n)  # type: ignore[misc]
        k = basis.nbr.shape[2]
        labels = torch.cat(
            [F.pad(m.labels, (0, k - m.labels.shape[2], 0, n - m.labels.shape[1])) for m in meshes]  # type: ignore[union-attr]
        )
    return FlowBatch([m.id for m in meshes], coords, valid, z, occ, basis, labels)


def collate_packs(res: int) -> Any:
    """The trainer's collate: a local batch of packs becomes one padded `FlowBatch`."""

    def collate(packs: list[list[FlowMesh]]) -> FlowBatch:
        return collate_flow([m for p in packs for m in p], res)

    return collate
