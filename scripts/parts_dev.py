"""Dev-set figures of part-wise generation (issue 14): K = 1, 2, 4 parts, N per part.

Per dev mesh (one-component OBJ of --meshes, not in data/raw or tests/data, at most
--max-vertices), the condition is its surface sample (as `lato2 generate` takes a mesh);
N is --num-vertices; reported: vertices, faces and CD-L1 against the normalised mesh.

    python scripts/parts_dev.py --meshes DIR --models build --out build/parts_dev.json \
        [--gallery DIR]   # parts_k1.png, parts_k2.png, parts_k4.png: one row per mesh
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from edit_dev import dev_meshes

from lato2.config import load_params
from lato2.generate.evaluate import surface_scores
from lato2.generate.parts import generate_parts
from lato2.generate.pipeline import generate, load_models
from lato2.generate.plot import GalleryRow, gallery_png
from lato2.metrics.sampling import sample_surface
from lato2.utils.atomic import write_bytes
from lato2.utils.seeding import rng_for
from lato2.vflow.sample import sampler_of

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--meshes", type=Path, required=True, help="folder of dev meshes")
    ap.add_argument("--models", type=Path, default=ROOT / "build")
    ap.add_argument("--params", type=Path, default=ROOT / "params.yaml")
    ap.add_argument("--max-vertices", type=int, default=1100)
    ap.add_argument("--num-vertices", type=int, default=400)
    ap.add_argument("--limit", type=int, default=3, help="first meshes only (CPU time)")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--gallery", type=Path, default=None, help="folder for parts_k{K}.png")
    args = ap.parse_args()
    params, models = load_params(args.params), load_models(args.models)
    sampler = sampler_of(params, None, None, None)
    rows, shown = [], {1: [], 2: [], 4: []}
    for name, mesh in list(dev_meshes(args.meshes, args.max_vertices).items())[: args.limit]:
        tri, _ = mesh.triangulate()
        rng = rng_for(sampler.seed, "condition", name)
        pts, nrm = sample_surface(mesh.vertices, tri, params.sample.num_points, rng)
        for k in (1, 2, 4):
            n = args.num_vertices
            if k == 1:
                g = generate(pts, nrm, n, models, params, sampler, name)
            else:
                g = generate_parts(pts, nrm, n, k, models, params, sampler, "union", name)
            cd = surface_scores(g.mesh, mesh, params)["cd_l1"]
            rows.append({"mesh": name, "parts": k, "vertices": g.mesh.num_vertices,
                         "faces": g.mesh.num_faces, "cd_l1": cd})  # fmt: skip
            print(json.dumps(rows[-1]), flush=True)
            title = f"K={k}: {g.mesh.num_vertices} v, CD-L1 {cd:.3f}"
            shown[k].append(GalleryRow(name, pts, g.mesh, mesh, title))
    if args.gallery:
        for k, gallery in shown.items():
            write_bytes(args.gallery / f"parts_k{k}.png", gallery_png(gallery))
    if args.out:
        args.out.write_text(json.dumps(rows, indent=1, sort_keys=True))


if __name__ == "__main__":
    main()
