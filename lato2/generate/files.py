"""`lato2 generate` on files: read a condition (point cloud or mesh), normalise it into the
models' frame, generate, and write the mesh back in the condition's own frame.

A mesh file (OBJ or PLY with faces, GLB, glTF, STL, OFF) is surface-sampled (area-uniform,
``sample.num_points`` points with face normals, seeded): that is the kind of cloud the V-Flow
conditions on. A point file (PLY or OBJ without faces, XYZ/TXT, NPY) is used as given.
Nothing is written on an error, and every error is one line (`MeshFormatError`, ValueError).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from lato2.config import Params
from lato2.generate.parts import CONNECT, generate_parts
from lato2.generate.pipeline import Generated, generate, load_models
from lato2.mesh.io import MeshFormatError, load_mesh
from lato2.mesh.normalize import bbox_transform
from lato2.mesh.points import MESH_FORMATS, POINT_FORMATS, load_points, save_mesh
from lato2.metrics.sampling import sample_surface
from lato2.utils.seeding import rng_for
from lato2.vflow.sample import Sampler

MESH_ONLY = (".glb", ".gltf", ".stl", ".off")


def load_condition(
    path: str | Path, num_points: int, seed: int
) -> tuple[np.ndarray, np.ndarray | None]:
    """``(points [P,3], normals [P,3] or None)`` of a condition file, in its own frame."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in (*POINT_FORMATS, *MESH_ONLY):
        raise MeshFormatError(
            f"{path}: unsupported condition {ext!r} (use {', '.join((*POINT_FORMATS, *MESH_ONLY))})"
        )
    if not path.is_file():
        raise MeshFormatError(f"{path}: no such file")
    if ext in (".obj", ".ply", *MESH_ONLY):
        try:
            mesh = load_mesh(path)
        except MeshFormatError:
            if ext in MESH_ONLY:
                raise
            mesh = None
        if mesh is not None and mesh.num_faces:
            tri, _ = mesh.triangulate()
            rng = rng_for(seed, "condition", path.name)
            try:
                return sample_surface(mesh.vertices, tri, num_points, rng)
            except ValueError as e:
                raise MeshFormatError(f"{path}: {e}") from None
    return load_points(path)


def generate_file(
    condition: str | Path,
    out: str | Path,
    num_vertices: int,
    models_dir: str | Path,
    params: Params,
    sampler: Sampler,
    report: Callable[[str], None] | None = None,
    parts: int = 1,
    part_connect: str = "union",
) -> Generated:
    """Generate a mesh for the condition file and write it to ``out`` (OBJ, PLY or GLB);
    ``parts`` > 1: part-wise (`lato2.generate.parts`), ``num_vertices`` per part."""
    out = Path(out)
    if out.suffix.lower() not in MESH_FORMATS:
        raise ValueError(f"{out}: output must be one of {', '.join(MESH_FORMATS)}")
    if parts < 1 or part_connect not in CONNECT:
        raise ValueError(f"--parts {parts} --part-connect {part_connect!r}: need K >= 1 and "
                         f"one of {', '.join(CONNECT)}")  # fmt: skip
    pts, nrm = load_condition(condition, params.sample.num_points, sampler.seed)
    if len(pts) < 16:
        raise ValueError(f"{condition}: {len(pts)} points; a condition needs at least 16")
    centre, scale = bbox_transform(pts, str(condition))
    models = load_models(models_dir)
    x = (pts - centre) / scale
    if parts > 1:
        g = generate_parts(x, nrm, num_vertices, parts, models, params, sampler, part_connect,
                           "generate", report)  # fmt: skip
    else:
        g = generate(x, nrm, num_vertices, models, params, sampler, "generate", report)
    save_mesh(out, g.mesh.with_vertices(g.mesh.vertices * scale + centre), reference=pts)
    return g
