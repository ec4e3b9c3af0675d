"""Generation with and without each step of `lato2.generate.refine` (docs/experiments.md,
Session 11), on the generate stage's meshes and models.

Rows: the paper's path (the N most probable voxels, no snap, no hole closing); + thinning
(oversample k, farthest-point sampling to N); + snapping; + spreading (session 14); + hole
closing (the default); and a model-free reference that skips the V-Flow and the V-VAE: the
condition points themselves, thinned to N, through the same refinement, T-Flow and hole
closing. The last row says how much of the result the learned vertex placement gives.

    python scripts/generate_ablation.py --store build/samples --models build --out F \
        [--params P] [--split all] [--rows reference,paper]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from lato2.config import load_params
from lato2.generate import pipeline
from lato2.generate.stage import eval_generate

KEYS = ("cd_l1", "cd_l2", "hd", "nc", "boundary_edge_share", "num_polygons", "quad_share",
        "vertex_count_rel_err", "seconds")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--store", default="build/samples")
    ap.add_argument("--models", default="build")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--split", default=None, help="train, val, test or all (generate.split)")
    ap.add_argument("--rows", default="", help="only rows whose name holds one of these (comma)")
    a = ap.parse_args()
    base = load_params(a.params)
    g = base.generate
    rows = {
        "paper path": dict(vertex_oversample=1, snap=False, close_holes=False),
        "+ thinning": dict(snap=False, close_holes=False),
        "+ snapping": dict(close_holes=False, spread_iterations=0),
        "+ spreading": dict(close_holes=False),
        "+ hole closing (default)": {},
        "reference: condition points, no V-Flow": {},
    }
    if a.rows:
        rows = {k: v for k, v in rows.items() if any(w in k for w in a.rows.split(","))}
    out = {}
    real = pipeline.generate_vertices
    for name, update in rows.items():
        p = base.model_copy(update={"generate": g.model_copy(update=update)})
        if name.startswith("reference"):

            def points_only(models, points, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003, ANN202
                v = np.asarray(points, np.float64)
                return None, None, v

            pipeline.generate_vertices = points_only
        try:
            m = eval_generate(a.store, None, p, a.models, a.split)
        finally:
            pipeline.generate_vertices = real
        out[name] = {k: m[k] for k in KEYS}
        print(name, {k: round(float(v), 4) for k, v in out[name].items()}, flush=True)
    out["poisson"] = {k[len("poisson_") :]: m[k] for k in m if k.startswith("poisson_")}
    a.out.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
