"""One mesh's store record: cluster, sample the VDF, tabulate every array the store keeps.

A mesh that cannot be sampled (unreadable, outside the unit cube, no faces left after
clustering, zero area) becomes a rejected record with a reason, never a crash of the stage.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lato2.config import Params
from lato2.data.cells import unique_cells
from lato2.data.cluster import cluster_vertices
from lato2.data.sources import SourceMesh
from lato2.data.split import split_of
from lato2.data.vdf import DegenerateMeshError, sample_vdf
from lato2.mesh.obj import MeshFormatError, load_obj
from lato2.utils.seeding import rng_for

CUBE_TOLERANCE = 1e-5  # inputs are normalised into [-0.5, 0.5]^3 up to float printing

# name -> (dtype, row shape). Every array is stored concatenated over a shard's meshes.
ARRAYS: dict[str, tuple[str, tuple[int, ...]]] = {
    "points": ("float32", (3,)),
    "normals": ("float32", (3,)),
    "vdf": ("float32", (9,)),
    "mode": ("uint8", ()),
    "vertices": ("float32", (3,)),
    "fine_coords": ("int32", (3,)),
    "fine_offsets": ("float32", (3,)),
    "edges": ("int32", (2,)),
    "faces_tri": ("int32", (3,)),
    "faces_poly_index": ("int32", ()),
    "faces_poly_size": ("int32", ()),
    "coarse_coords": ("int32", (3,)),
}
VERTEX_INDEX_ARRAYS: tuple[str, ...] = ("edges", "faces_tri", "faces_poly_index")


class RejectedMesh(ValueError):
    """Raised inside processing; its message is the reason recorded in the store manifest."""


@dataclass
class MeshRecord:
    id: str
    folder: str
    source: str
    split: str
    status: str  # "ok" or "rejected"
    reason: str = ""
    stats: dict[str, int] = field(default_factory=dict)
    arrays: dict[str, np.ndarray] = field(default_factory=dict)


def _arrays(item: SourceMesh, params: Params) -> tuple[dict[str, np.ndarray], dict[str, int]]:
    try:
        mesh = load_obj(item.path)
    except (MeshFormatError, ValueError) as exc:
        raise RejectedMesh(f"unreadable mesh: {exc}") from None
    if mesh.num_faces == 0:
        raise RejectedMesh("mesh has no faces")
    extent = float(np.abs(mesh.vertices).max())
    if not np.isfinite(extent) or extent > 0.5 + CUBE_TOLERANCE:
        raise RejectedMesh(f"vertices outside [-0.5,0.5]^3 (max |coord| {extent:.6g})")
    cm = cluster_vertices(mesh, params.grid.fine_res)
    if cm.mesh.num_faces == 0:
        raise RejectedMesh("no faces left after vertex clustering")
    rng = rng_for(params.seed, "sample", item.id)
    try:
        s = sample_vdf(cm.mesh, params.sample.num_points, rng, params.sample.normalize_vdf)
    except DegenerateMeshError as exc:
        raise RejectedMesh(str(exc)) from None
    clustered = cm.mesh
    vertices = clustered.vertices.astype(np.float32)
    tris, _ = clustered.triangulate()
    occupied = np.concatenate([vertices, s.points])
    arrays = {
        "points": s.points,
        "normals": s.normals,
        "vdf": s.vdf,
        "mode": s.mode,
        "vertices": vertices,
        "fine_coords": cm.fine_coords,
        "fine_offsets": cm.fine_offsets,
        "edges": clustered.edges().astype(np.int32),
        "faces_tri": tris.astype(np.int32),
        "faces_poly_index": clustered.face_index.astype(np.int32),
        "faces_poly_size": clustered.face_size.astype(np.int32),
        "coarse_coords": unique_cells(occupied, params.grid.latent_res),
    }
    stats = {
        "num_input_vertices": mesh.num_vertices,
        "num_vertices": clustered.num_vertices,
        "num_edges": len(arrays["edges"]),
        "num_faces": clustered.num_faces,
        "num_tris": len(tris),
        "num_collisions": cm.num_collisions,
        "num_dropped_faces": cm.num_dropped_faces,
        "num_points": len(s.points),
        "num_coarse": len(arrays["coarse_coords"]),
    }
    return arrays, stats


def process_mesh(item: SourceMesh, params: Params) -> MeshRecord:
    """The record of one mesh; depends on (params, the mesh file) only."""
    record = MeshRecord(
        id=item.id,
        folder=item.folder,
        source=item.source,
        split=split_of(item.id, params.split),
        status="ok",
    )
    try:
        record.arrays, record.stats = _arrays(item, params)
    except RejectedMesh as exc:
        record.status, record.reason = "rejected", str(exc)
    return record
