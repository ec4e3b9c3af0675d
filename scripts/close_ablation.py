"""Hole closing after the T-Flow, step by step (docs/experiments.md, Session 12).

Each mesh of the store is generated once with `generate.close.close_holes` off (the default
models, the default sampler), and the same surface is then closed in each way below and
scored against the store's mesh: no closing; each loop's fill taken whole or not at all
(`close.fill_unit: loop`); each fill triangle that cuts nothing (`triangle`); + the generated
faces that cut another face dropped first (`close.drop_self_intersecting`); + a 4-edge hole
among quads filled as one quad (`repair(quads=True)`, session 12's default); + holes reopened
where a fold blocks their fill (`generate.close.regrow_rounds`); + the holes still open fanned
from a new centre vertex (`generate.close.centre_fill`, session 14); + triangle pairs flipped
toward the condition's normals (`generate.normal_flip_passes`, session 13); + the faces that
lean off the condition's surface dropped first (`generate.min_normal_agreement: 0.4`,
session 14: the default, i.e. `lato2.generate.refine.close_surface` itself); and, instead,
the same filter at 0.65.

    python scripts/close_ablation.py --store build/samples --models build --out F [--split all]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from lato2.config import load_params
from lato2.config.generate import GenerateConfig
from lato2.data.store import open_store
from lato2.generate.evaluate import (
    boundary_edge_share,
    evaluate_mesh,
    quad_share,
    surface_scores,
)
from lato2.generate.pipeline import load_models
from lato2.generate.refine import close_surface
from lato2.generate.stage import chosen_meshes
from lato2.mesh.intersect import self_intersecting_mask
from lato2.mesh.polymesh import PolyMesh
from lato2.topology.repair import repair
from lato2.vflow.data import condition_pool
from lato2.vflow.sample import sampler_of

VARIANTS = {
    "no closing": None,
    "loop unit": dict(unit="loop", drop=False, quads=False),
    "triangle unit": dict(unit="triangle", drop=False, quads=False),
    "+ drop crossing faces": dict(unit="triangle", drop=True, quads=False),
    "+ quad holes": dict(unit="triangle", drop=True, quads=True),
    "+ regrow": dict(
        lib={"min_normal_agreement": 0.0, "normal_flip_passes": 0}, close={"centre_fill": False}
    ),
    "+ centre fans": dict(lib={"min_normal_agreement": 0.0, "normal_flip_passes": 0}),
    "+ normal flips": dict(lib={"min_normal_agreement": 0.0}),
    "+ normal agreement 0.4 (default)": dict(lib={}),
    "normal agreement 0.65 instead": dict(lib={"min_normal_agreement": 0.65}),
}


def closed(mesh: PolyMesh, c: dict | None, g: GenerateConfig, pts, nrm) -> PolyMesh:
    """``mesh`` closed as `lato2.generate.refine.close_surface` does, with variant ``c``."""
    v, polys = mesh.vertices, [np.asarray(p, np.int64) for p in mesh.polygons()]
    if c is None or not polys:
        return mesh
    if "lib" in c:  # the library's own closing, with the row's overrides
        close = g.close.model_copy(update={"close_holes": True, **c.get("close", {})})
        return close_surface(mesh, g.model_copy(update={"close": close, **c["lib"]}), pts, nrm)
    every = np.ones(len(v), bool)
    rules = {"fill_unit": c["unit"], "drop_self_intersecting": c["drop"], "regrow_rounds": 0}
    new, fill = repair(v, [], polys, every, None, g.close.model_copy(update=rules), c["quads"])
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
    off = g.model_copy(update={"close": g.close.model_copy(update={"close_holes": False})})
    params = base.model_copy(update={"generate": off})
    store, models = open_store(a.store), load_models(a.models)
    split = g.split if a.split is None else a.split
    idx = chosen_meshes(store, None if split == "all" else split, 0 if a.split else g.max_meshes)
    rows: dict[str, list] = {k: [] for k in VARIANTS}
    for i in idx:
        r = evaluate_mesh(models, store, i, params, sampler_of(params), 1.0, anchor=False)
        pts, nrm = condition_pool(store.get(int(i), keys=("points", "normals", "mode")))
        for name, c in VARIANTS.items():
            t0 = time.perf_counter()
            m = closed(r.ours, c, g, pts, nrm)
            dt = time.perf_counter() - t0
            s = surface_scores(m, r.truth, params)
            rows[name].append(
                dict(cd_l1=s["cd_l1"], nc=s["nc"], boundary_edge_share=boundary_edge_share(m),
                     gt_boundary_edge_share=boundary_edge_share(r.truth), quad_share=quad_share(m),
                     self_intersecting=int(self_intersecting_mask(m).sum()),
                     polygons=m.num_faces, seconds=dt,
                     used_vertices=len(np.unique(m.face_index)) / m.num_vertices)
            )  # fmt: skip
        print(r.id, flush=True)
    out = {k: {c: float(np.mean([x[c] for x in v])) for c in v[0]} for k, v in rows.items()}
    out["num_meshes"] = len(idx)
    a.out.write_text(json.dumps(out, indent=1))
    for k, v in out.items():
        print(k, v if not isinstance(v, dict) else {c: round(x, 4) for c, x in v.items()})


if __name__ == "__main__":
    main()
