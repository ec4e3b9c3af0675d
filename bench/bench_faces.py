"""Face recovery bench: per-mesh F1 table on ground-truth edges; time on a ~100K-edge graph; and
the speed ratio against a release-style networkx clique + chordless-cycle search, measured in
the same run (on the ~8K-edge goathead graph: networkx needs minutes there already). Both
graphs come from ``data/raw/oded_goathead.obj`` (the large one: two midpoint subdivisions).

    python bench/bench_faces.py [--table] [--sides N] [--folder DIR ...]

``--sides`` defaults to the pipeline's ``topo.max_face_sides``; ``--folder`` (repeatable)
replaces the table's default folder, ``data/raw``. The machine's load average is
printed with every timing (the bar is measured on a shared machine).
Last line: ``speedup_vs_networkx: X.XX``.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from lato2.config.topo import TopoConfig
from lato2.mesh.polymesh import PolyMesh
from lato2.topology import recover_faces
from lato2.topology.evaluate import face_scores
from lato2.topology.reference import load_reference, mesh_files, reference_polygons

ROOT = Path(__file__).resolve().parents[1]


def networkx_faces(edges: np.ndarray) -> list[list[int]]:
    """The straightforward reference: every 3-clique a triangle, every chordless 4-cycle a quad."""
    import networkx as nx

    g = nx.Graph()
    g.add_edges_from(edges.tolist())
    faces = []
    for c in nx.enumerate_all_cliques(g):  # yields cliques by increasing size
        if len(c) > 3:
            break
        if len(c) == 3:
            faces.append(c)
    faces += [c for c in nx.chordless_cycles(g, length_bound=4) if len(c) == 4]
    return faces


GOATHEAD = ROOT / "data" / "raw" / "oded_goathead.obj"  # the largest committed mesh (triangles)


def big_graph() -> tuple[np.ndarray, np.ndarray]:
    """Ground-truth edges of the goathead after two midpoint subdivisions (~130K edges)."""
    import trimesh

    m = load_reference(GOATHEAD)
    v, f = m.vertices, m.face_index.reshape(-1, 3)
    for _ in range(2):
        v, f = trimesh.remesh.subdivide(v, f)
    return v, PolyMesh.from_triangles(v, f).edges()


def _load() -> str:
    return "load average " + " ".join(f"{a:.2f}" for a in os.getloadavg())


def table(folders: list[Path], sides: int) -> None:
    for folder in folders:
        rows = []
        print(f"\n{folder}  (max_face_sides={sides})")
        print(
            f"{'mesh':44s} {'faces':>6s} {'F1':>7s} {'P':>7s} {'R':>7s} {'tri':>7s} {'quad':>7s} {'ngon':>7s}"
        )
        for path in mesh_files(folder):
            m = load_reference(path)
            gt = reference_polygons(m)
            s = face_scores(recover_faces(m.vertices, m.edges(), max_face_sides=sides), gt)
            cls = {k: s[k].f1 if s[k].num_gt else float("nan") for k in ("tri", "quad", "ngon")}
            rows.append([s["all"].f1, cls["tri"], cls["quad"], cls["ngon"]])
            print(
                f"{path.name[:44]:44s} {len(gt):6d} {s['all'].f1:7.4f} {s['all'].precision:7.4f} "
                f"{s['all'].recall:7.4f} {cls['tri']:7.4f} {cls['quad']:7.4f} {cls['ngon']:7.4f}"
            )
        if rows:
            r = np.array(rows)
            print(
                f"mean over {len(r)} meshes: F1 {r[:, 0].mean():.4f} (min {r[:, 0].min():.4f}); "
                f"tri {np.nanmean(r[:, 1]):.4f} quad {np.nanmean(r[:, 2]):.4f} "
                f"ngon {np.nanmean(r[:, 3]):.4f} (class means over meshes that have the class); "
                f"{_load()}"
            )


def _best_of(fn, repeats: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def speed(sides: int) -> float:
    """Absolute time on the ~130K-edge graph (at 4 sides and at ``sides``); the networkx ratio
    on the goathead (~8K edges), because networkx's chordless-cycle search takes minutes there."""
    v, e = big_graph()
    recover_faces(v, e)  # warm-up
    print(f"\n~130K graph: {len(v)} vertices, {len(e)} edges")
    for k in sorted({4, sides}):
        t_big, faces = _best_of(lambda k=k: recover_faces(v, e, max_face_sides=k), 3)
        print(
            f"recover_faces(max_face_sides={k}): {t_big:.3f} s (best of 3), {len(faces)} faces; "
            f"{_load()}"
        )
    m = load_reference(GOATHEAD)
    ev = m.edges()
    t_ours, ours = _best_of(lambda: recover_faces(m.vertices, ev), 3)
    t_nx, ref = _best_of(lambda: networkx_faces(ev), 1)
    print(f"goathead graph: {m.num_vertices} vertices, {len(ev)} edges")
    print(f"recover_faces: {t_ours:.3f} s (best of 3), {len(ours)} faces")
    print(f"networkx cliques + chordless 4-cycles: {t_nx:.3f} s, {len(ref)} faces; {_load()}")
    return t_nx / t_ours


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--table", action="store_true", help="print the per-mesh F1 table")
    ap.add_argument("--sides", type=int, default=TopoConfig().max_face_sides)
    ap.add_argument("--folder", type=Path, action="append")
    args = ap.parse_args()
    if args.table:
        table(args.folder or [ROOT / "data/raw"], args.sides)
    print(f"speedup_vs_networkx: {speed(args.sides):.2f}")


if __name__ == "__main__":
    main()
