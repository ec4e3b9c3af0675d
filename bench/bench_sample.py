"""VDF sampling speed against a straightforward trimesh reference, measured in the same run.

Reference: ``trimesh.sample.sample_surface`` (area-weighted face points) plus a per-point
lookup of each point's face (normal, three vertices sorted into the canonical order, unit
displacements): the same 15 channels, face points only. Ours samples all four modes.

    python bench/bench_sample.py [--mesh PATH] [--points N] [--repeats R]

The last line printed is ``speedup_vs_trimesh: X.XX`` (best reference time / best ours).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh

from lato2.data.cluster import cluster_vertices
from lato2.data.vdf import NORMALIZE_EPS, canonical_rank, sample_vdf
from lato2.mesh.normalize import normalize
from lato2.mesh.obj import load_obj
from lato2.mesh.polymesh import PolyMesh
from lato2.utils.seeding import rng_for

RAW = Path(__file__).resolve().parents[1] / "data" / "raw"


def largest_raw_mesh() -> Path:
    """The OBJ in data/raw with the most polygons (the issue's benchmark mesh)."""
    return max(sorted(RAW.glob("*.obj")), key=lambda p: load_obj(p).num_faces)


def reference(mesh: PolyMesh, num_points: int, seed: int) -> np.ndarray:
    """[K,15] position, normal, canonical unit displacements; face points via trimesh."""
    tris, _ = mesh.triangulate()
    tm = trimesh.Trimesh(mesh.vertices, tris, process=False)
    points, face = trimesh.sample.sample_surface(tm, num_points, seed=seed)
    rank = canonical_rank(tm.vertices)
    corners = tm.faces[face]  # per-point lookup of the face's vertices
    corners = np.take_along_axis(corners, np.argsort(rank[corners], axis=1), axis=1)
    d = tm.vertices[corners] - points[:, None, :]
    d /= np.linalg.norm(d, axis=2, keepdims=True) + NORMALIZE_EPS
    return np.concatenate([points, tm.face_normals[face], d.reshape(-1, 9)], axis=1)


def _best_interleaved(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Best wall time of each function, alternating them so load changes hit both alike."""
    best = dict.fromkeys(fns, float("inf"))
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", type=Path, default=None, help="default: largest OBJ in data/raw")
    ap.add_argument("--points", type=int, default=819_200)
    ap.add_argument("--fine-res", type=int, default=1024)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()

    path = args.mesh or largest_raw_mesh()
    mesh = cluster_vertices(normalize(load_obj(path)), args.fine_res).mesh
    print(f"mesh: {path.name} V={mesh.num_vertices} F={mesh.num_faces} K={args.points}")
    best = _best_interleaved(
        {
            "ours": lambda: sample_vdf(mesh, args.points, rng_for(0, "sample", "bench"), True),
            "ref": lambda: reference(mesh, args.points, 0),
        },
        args.repeats,
    )
    ours, ref = best["ours"], best["ref"]
    print(f"ours_s: {ours:.4f}")
    print(f"trimesh_reference_s: {ref:.4f}")
    print(f"speedup_vs_trimesh: {ref / ours:.2f}")


if __name__ == "__main__":
    main()
