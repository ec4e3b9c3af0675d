"""Issue 30's per-mesh targets for generation, on any store: how many meshes have a
boundary-edge share above 2x the truth's + 0.005, and how many a surface drift p99 more
than 1% of the diagonal above the truth's own, beside CD-L1, |NC|, non-manifold edges and
components.

    python scripts/generate_targets.py --store STORE --params P [--models build] [--split all]

For the dev set, STORE is built as docs/experiments.md's terms say and P sets
``generate.max_meshes: 0``. Writes nothing; one line of totals, then one line per mesh.
"""

from __future__ import annotations

import argparse

import numpy as np

from lato2.config import load_params
from lato2.data.store import open_store
from lato2.generate.evaluate import evaluate_mesh
from lato2.generate.pipeline import load_models
from lato2.generate.stage import chosen_meshes
from lato2.vflow.sample import sampler_of


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", required=True)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--models", default="build")
    ap.add_argument("--split", default="all", help="a split, or all (every mesh of the store)")
    a = ap.parse_args()
    p = load_params(a.params)
    store, models = open_store(a.store), load_models(a.models)
    idx = list(range(len(store.ids))) if a.split == "all" else chosen_meshes(store, a.split, 0)
    rows = []
    for i in idx:
        r = evaluate_mesh(models, store, i, p, sampler_of(p), 1.0, anchor=False)
        ours, truth = r.scores["quality"]["ours"], r.scores["quality"]["truth"]
        bnd, t_bnd = ours["boundary_edge_share"] or 0.0, truth["boundary_edge_share"] or 0.0
        excess = (ours["surface_drift_p99"] or 1.0) - (truth["surface_drift_p99"] or 0.0)
        rows.append((r.id, r.scores["cd_l1"], r.scores["nc"], bnd, t_bnd, excess,
                     ours["non_manifold_edges"], ours["components"]))  # fmt: skip
    cd, nc = np.mean([r[1] for r in rows]), np.mean([r[2] for r in rows])
    over_b = sum(r[3] > 2 * r[4] + 0.005 for r in rows)
    over_d = sum(r[5] > 0.01 for r in rows)
    print(f"{len(rows)} meshes: CD-L1 {cd:.4f} |NC| {nc:.4f} boundary {np.mean([r[3] for r in rows]):.4f}"
          f" (truth {np.mean([r[4] for r in rows]):.4f}); over the boundary target {over_b},"
          f" over the drift target {over_d} (excess max {max(r[5] for r in rows):.4f}, median"
          f" {np.median([r[5] for r in rows]):.4f}); non-manifold edges {sum(r[6] for r in rows)};"
          f" components {np.mean([r[7] for r in rows]):.1f}")  # fmt: skip
    for r in rows:
        print(f"  {r[0]}: CD-L1 {r[1]:.4f} |NC| {r[2]:.3f} boundary {r[3]:.4f} (truth {r[4]:.4f})"
              f" drift excess {r[5]:+.4f} components {r[7]}")  # fmt: skip


if __name__ == "__main__":
    main()
