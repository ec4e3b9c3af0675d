"""`lato2 generate` of a 1,000-vertex mesh, end to end, next to the Screened Poisson anchor.

The condition is 8,192 area-uniform surface points (+ normals) of a data/raw mesh, normalised
like any user file. Prints the seconds of each stage of ours (structure S, V-Flow + V-VAE,
T-Flow + T-VAE + faces) and of Poisson + quadric decimation to the same count on the same
points, one torch thread, the shared 2-core CPU. Needs trained models (``--models``, the
folder holding vvae/, tvae/, vflow/, tflow/). Last line: ``speedup_vs_poisson: X`` (Poisson
seconds over ours, same run; the issue's target is >= 1):

    python bench/bench_generate.py [--models build] [--mesh NAME] [--num-vertices 1000]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch

from lato2.config import load_params
from lato2.generate.anchor import poisson_mesh
from lato2.generate.files import load_condition
from lato2.generate.pipeline import generate, load_models
from lato2.mesh.normalize import bbox_transform
from lato2.vflow.sample import sampler_of

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", default="build")
    ap.add_argument("--mesh", default="goathead")
    ap.add_argument("--num-vertices", type=int, default=1000)
    ap.add_argument("--params", default=str(ROOT / "params.yaml"))
    a = ap.parse_args()
    torch.set_num_threads(1)
    params = load_params(a.params)
    path = next((ROOT / "data" / "raw").glob(f"*{a.mesh}*.obj"))
    pts, nrm = load_condition(path, params.sample.num_points, params.seed)
    centre, scale = bbox_transform(pts, str(path))
    pts = (pts - centre) / scale
    models = load_models(a.models)
    t0 = time.perf_counter()
    g = generate(pts, nrm, a.num_vertices, models, params, sampler_of(params), "bench")
    ours = time.perf_counter() - t0
    for stage, sec in g.seconds.items():
        print(f"ours {stage}: {sec:.3f} s")
    print(f"ours total: {ours:.3f} s ({g.mesh.num_vertices} vertices, {g.mesh.num_faces} faces)")
    t0 = time.perf_counter()
    p = poisson_mesh(pts, nrm, a.num_vertices, params.generate.poisson_depth)
    poisson = time.perf_counter() - t0
    print(f"poisson + decimation: {poisson:.3f} s ({p.num_vertices} vertices)")
    print(f"speedup_vs_poisson: {poisson / ours:.3f}")


if __name__ == "__main__":
    main()
