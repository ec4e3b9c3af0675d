"""Part-wise generation (issue 14): more vertices than one latent volume holds.

Rule: S is split into K parts by k-means on the active cells' indices (farthest-point
seeds from the cell nearest S's centroid, then Lloyd steps; ties to the lowest part, so
deterministic). Each part's bounding box of cells is mapped to the full cube (`PartFrame`),
its crop of the condition (the points in its cells) is normalised the same way, the V-Flow
and the V-VAE run at full latent capacity with the per-part count N, and the vertices are
mapped back. Connectivity: ``union`` runs one T-Flow pass over the union of the parts'
vertices (c_g from the whole S); ``stitch`` connects each part alone in its own frame and
stitches the parts (`lato2.edit.stitch`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lato2.config import Params
from lato2.edit.stitch import stitch
from lato2.generate.pipeline import (
    Generated,
    Models,
    connect_on,
    finish_surface,
    sample_vertices,
)
from lato2.grid import voxelize
from lato2.tflow.connect import connect_loaded
from lato2.vflow.sample import Sampler
from lato2.vflow.structure import PointStructure

CONNECT = ("union", "stitch")


def partition_cells(cells: np.ndarray, k: int, iterations: int = 20) -> np.ndarray:
    """``[C]`` part label in ``0..k-1`` of each cell ``[C,3]`` (module docstring)."""
    c = np.asarray(cells, np.float64).reshape(-1, 3)
    if k < 1:
        raise ValueError(f"--parts must be >= 1, got {k}")
    if k > len(c):
        raise ValueError(f"--parts {k}: S has only {len(c)} cells")
    seeds = [int(np.argmin(np.linalg.norm(c - c.mean(0), axis=1)))]
    dist = np.linalg.norm(c - c[seeds[0]], axis=1)
    for _ in range(1, k):
        seeds.append(int(np.argmax(dist)))
        dist = np.minimum(dist, np.linalg.norm(c - c[seeds[-1]], axis=1))
    centres = c[seeds]
    label = np.zeros(len(c), np.int64)
    for _ in range(iterations):
        label = np.argmin(((c[:, None] - centres[None]) ** 2).sum(-1), axis=1)
        new = np.array([c[label == j].mean(0) if (label == j).any() else centres[j]
                        for j in range(k)])  # fmt: skip
        if np.array_equal(new, centres):
            break
        centres = new
    return label


@dataclass(frozen=True)
class PartFrame:
    """The affine map of a part's cell box onto the cube [-0.5, 0.5]^3: ``(x - centre) /
    scale``, the box's largest side becoming 1."""

    centre: np.ndarray  # [3]
    scale: float

    @classmethod
    def of_cells(cls, cells: np.ndarray, res: int) -> PartFrame:
        lo = np.asarray(cells).min(0) / res - 0.5
        hi = (np.asarray(cells).max(0) + 1) / res - 0.5
        return cls((lo + hi) / 2.0, float((hi - lo).max()))

    def to_part(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, np.float64) - self.centre) / self.scale

    def from_part(self, y: np.ndarray) -> np.ndarray:
        return np.asarray(y, np.float64) * self.scale + self.centre


def crop_condition(points: np.ndarray, part_cells: np.ndarray, res: int) -> np.ndarray:
    """``[P]`` bool: the condition points whose cell at ``res`` is one of ``part_cells``."""

    def keys(a: np.ndarray) -> np.ndarray:
        a = np.asarray(a, np.int64)
        return (a[:, 0] * res + a[:, 1]) * res + a[:, 2]

    return np.isin(keys(voxelize(points, res)), keys(part_cells))


def generate_parts(
    points: np.ndarray,
    normals: np.ndarray | None,
    num_vertices: int,
    parts: int,
    models: Models,
    params: Params,
    sampler: Sampler,
    connect: str = "union",
    key: str = "generate",
    report: Callable[[str], None] | None = None,
) -> Generated:
    """`generate` with S split into ``parts`` parts, ``num_vertices`` each (module
    docstring); ``points`` already normalised to the cube."""
    if connect not in CONNECT:
        raise ValueError(f"--part-connect must be one of {', '.join(CONNECT)}, got {connect!r}")
    say = report or (lambda _: None)
    t0 = time.perf_counter()
    res = models.vertex.flow.config.latent_res
    cells = PointStructure(sampler.dilation)(np.asarray(points, np.float32), res)
    label = partition_cells(cells, parts)
    pieces, frames = [], []
    for j in range(parts):
        frame = PartFrame.of_cells(cells[label == j], res)
        inside = crop_condition(points, cells[label == j], res)
        if inside.sum() < 16:
            raise ValueError(f"part {j}: {int(inside.sum())} condition points; need 16")
        nrm = None if normals is None else normals[inside]
        local = frame.to_part(points[inside])
        v = sample_vertices(models.vertex, params.generate, sampler, local, nrm, num_vertices,
                            f"{key}/part{j}")  # fmt: skip
        say(f"part {j + 1}/{parts}: {int((label == j).sum())} cells, {len(v)} vertices")
        pieces.append(v)
        frames.append(frame)
    tm = models.topology
    if connect == "union":
        v = np.concatenate([f.from_part(p) for f, p in zip(frames, pieces, strict=True)])
        v = np.clip(v, -0.5, 0.5)  # a part's decoding may reach just past its box
        mesh = connect_on(v, cells, models, params, sampler, key)
    else:
        meshes = []
        for j, (f, p) in enumerate(zip(frames, pieces, strict=True)):
            m = connect_loaded(p, tm, params, seed=sampler.seed, key=f"{key}/part{j}")
            meshes.append(m.with_vertices(f.from_part(m.vertices)))
        mesh = stitch(meshes, tm, params, "none", seed=sampler.seed).mesh
    mesh = finish_surface(mesh, params, points, normals)
    say(f"parts joined ({connect}): {mesh.num_vertices} vertices, {mesh.num_faces} faces")
    return Generated(mesh, cells, {"parts": time.perf_counter() - t0})
