"""Hole closing after the T-Flow, step by step (docs/experiments.md, Session 12).

Each mesh of the store is generated once with `generate.close_holes` off (the default
models, the default sampler), and the same surface is then closed in each way below and
scored against the store's mesh: no closing; each loop's fill taken whole or not at all
(`fill_unit: loop`); each fill triangle that cuts nothing (`triangle`); + the generated faces
that cut another face dropped first (`drop_self_intersecting`); + a 4-edge hole among quads
filled as one quad (`close_holes(quads=True)`, the default).

    python scripts/close_ablation.py --store build/samples --models build --out F [--split all]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from lato2.config import load_params
from lato2.data.store import open_store
from lato2.edit.merge import repair
from lato2.edit.quality import self_intersecting_mask
from lato2.generate.evaluate import (
    boundary_edge_share,
    evaluate_mesh,
    quad_share,
    surface_scores,
)
from lato2.generate.pipeline import load_models
from lato2.generate.stage import chosen_meshes
from lato2.mesh.polymesh import PolyMesh
from lato2.vflow.stage import sampler_of

VARIANTS = {
    "no closing": None,
    "loop unit": dict(unit="loop", drop=False, quads=False),
    "triangle unit": dict(unit="triangle", drop=False, quads=False),
    "+ drop crossing faces": dict(unit="triangle", drop=True, quads=False),
    "+ quad holes (default)": dict(unit="triangle", drop=True, quads=True),
}


def closed(mesh: PolyMesh, c: dict | None, max_edges: int) -> PolyMesh:
    """``mesh`` closed as `lato2.generate.refine.close_surface` does, with variant ``c``."""
    v, polys = mesh.vertices, [np.asarray(p, np.int64) for p in mesh.polygons()]
    if c is None or not polys:
        return mesh
    every = np.ones(len(v), bool)
    new, fill = repair(v, [], polys, every, None, max_edges, c["unit"], c["drop"], quads=c["quads"])
    return PolyMesh.from_polygons(v, [*new, *fill])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--store", default="build/samples")
    ap.add_argument("--models", default="build")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--split", default=None, help="train, val, test or all (generate.split)")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    base = load_params(a.params)
    g = base.generate
    params = base.model_copy(update={"generate": g.model_copy(update={"close_holes": False})})
    store, models = open_store(a.store), load_models(a.models)
    split = g.split if a.split is None else a.split
    idx = chosen_meshes(store, None if split == "all" else split, 0 if a.split else g.max_meshes)
    rows: dict[str, list] = {k: [] for k in VARIANTS}
    for i in idx:
        r = evaluate_mesh(models, store, i, params, sampler_of(params), 1.0, anchor=False)
        for name, c in VARIANTS.items():
            t0 = time.perf_counter()
            m = closed(r.ours, c, g.max_hole_edges)
            dt = time.perf_counter() - t0
            s = surface_scores(m, r.truth, params)
            rows[name].append(
                dict(cd_l1=s["cd_l1"], nc=s["nc"], boundary_edge_share=boundary_edge_share(m),
                     gt_boundary_edge_share=boundary_edge_share(r.truth), quad_share=quad_share(m),
                     self_intersecting=int(self_intersecting_mask(m).sum()),
                     polygons=m.num_faces, seconds=dt)
            )  # fmt: skip
        print(r.id, flush=True)
    out = {k: {c: float(np.mean([x[c] for x in v])) for c in v[0]} for k, v in rows.items()}
    out["num_meshes"] = len(idx)
    a.out.write_text(json.dumps(out, indent=1))
    for k, v in out.items():
        print(k, v if not isinstance(v, dict) else {c: round(x, 4) for c, x in v.items()})


if __name__ == "__main__":
    main()
