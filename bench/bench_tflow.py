"""`lato2 connect`'s parts on a 1,000- and a 4,000-vertex set, next to ball pivoting.

Per size: seconds for T-Flow sampling (all Euler steps), T-VAE edge decoding and face
recovery, against pymeshlab ball pivoting (normals estimated from the vertices) on the same
vertices. One sampler step's FLOPs are counted with `torch.utils.flop_counter.FlopCounterMode`
through `lato2.nn.flops.flop_counter`, which adds the CPU attention kernel that torch's table
lacks (before session 10 this bench counted attention as 0 FLOPs). The achieved FLOP/s of the
sampler at the largest size (all steps, the once-per-sample basis included in the time) is
divided by the fp32 matmul FLOP/s measured in the same run (one thread each, the shared
2-core CPU):

    python bench/bench_tflow.py [--tflow build/tflow --tvae build/tvae]

The vertex sets are surface samples of data/raw's goathead (realistic spacing). Without
trained models (no --tflow / --tvae dirs) default-config models with random weights are
timed: sampling and decoding cost the same, face recovery then sees a meaningless graph.
Last line: ``mfu_vs_matmul: X``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
import trimesh

from lato2.config import load_params
from lato2.flow import generator_for, noise_like
from lato2.mesh.normalize import normalize_points
from lato2.mesh.obj import load_obj
from lato2.nn.flops import flop_counter
from lato2.nn.io import load_checked
from lato2.tflow.anchors import ball_pivoting
from lato2.tflow.basis import basis_args, latent_basis
from lato2.tflow.connect import face_config, flow_probs
from lato2.tflow.model import TFlow
from lato2.tflow.occupancy import occupancy_grid
from lato2.tflow.sample import LatentStats, sample_topology, structure_of
from lato2.topology.faces import recover_faces
from lato2.tvae.model import TVAE

ROOT = Path(__file__).resolve().parents[1]


def vertex_set(n: int) -> np.ndarray:
    m = load_obj(ROOT / "data" / "raw" / "oded_goathead.obj")
    tris, _ = m.triangulate()
    pts, _ = trimesh.sample.sample_surface_even(trimesh.Trimesh(m.vertices, tris), n, seed=0)
    return normalize_points(pts[:n]).astype(np.float32)


def matmul_flops(size: int = 1024, reps: int = 5) -> float:
    a, b = torch.randn(size, size), torch.randn(size, size)
    a @ b
    t = time.perf_counter()
    for _ in range(reps):
        a @ b
    return 2 * size**3 * reps / (time.perf_counter() - t)


def models(args: argparse.Namespace) -> tuple[TFlow, TVAE, LatentStats, bool]:
    p = load_params(args.params)
    if args.tflow.is_dir() and args.tvae.is_dir():
        return (
            load_checked(args.tflow, TFlow),
            load_checked(args.tvae, TVAE),
            LatentStats.load(args.tflow),
            True,
        )
    torch.manual_seed(0)
    dim = p.tflow.latent_dim
    st = LatentStats(np.zeros(dim, np.float32), np.ones(dim, np.float32))
    return TFlow(p.tflow), TVAE(p.tvae), st, False


@torch.no_grad()
def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 4000])
    ap.add_argument("--tflow", type=Path, default=ROOT / "build" / "tflow")
    ap.add_argument("--tvae", type=Path, default=ROOT / "build" / "tvae")
    ap.add_argument("--params", type=Path, default=ROOT / "params.yaml")
    ap.add_argument("--steps", type=int, default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    tflow, tvae, stats, trained = models(args)
    tflow.eval()
    tvae.eval()
    steps = args.steps or tflow.config.steps
    topo = face_config(load_params(args.params), tflow)
    print(f"models: {'trained' if trained else 'random init (default config)'}, {steps} steps")
    ref = matmul_flops()
    print(f"fp32 matmul reference: {ref / 1e9:.1f} GFLOP/s")
    achieved = 0.0
    for n in args.sizes:
        v = vertex_set(n)
        occ = structure_of(v, tflow.config.cg_res)
        t0 = time.perf_counter()
        s = sample_topology(tflow, stats, v, occ, steps, tflow.config.rescale, 0, "bench", tvae)
        t1 = time.perf_counter()
        pred = tvae.decode_edges(v, s.z)
        if tflow.config.face_weak_prob is not None:
            pred = flow_probs(pred, s)
        t2 = time.perf_counter()
        e, pr = pred.edges.numpy(), pred.probs.numpy()
        dense = 2 * len(e) > tvae.config.recover_max_degree * n
        faces = (
            [] if dense else recover_faces(v.astype(np.float64), e, pr, topo.max_face_sides, topo)
        )
        t3 = time.perf_counter()
        ball_pivoting(v)
        t4 = time.perf_counter()
        # FLOPs of one sampler step: one velocity evaluation
        zt = noise_like((1, n, tflow.config.latent_dim), generator_for(0, "bench"))
        coords, valid = torch.from_numpy(v)[None], torch.ones(1, n, dtype=torch.bool)
        grid = occupancy_grid([torch.as_tensor(occ)], tflow.config.cg_res)
        basis = None
        if tflow.config.parametrisation == "sketch":  # computed once per sample, not per step
            basis = latent_basis(
                tvae, coords, valid, stats.mean, stats.std, **basis_args(tflow.config)
            )
        with flop_counter() as fc:
            tflow(
                zt, torch.full((1,), 0.5), coords, valid, grid, torch.zeros(1, dtype=torch.bool),
                basis,
            )  # fmt: skip
        flops = fc.get_total_flops()
        achieved = flops * steps / (t1 - t0)
        ours = t3 - t0
        print(
            f"N={n}: sample {t1 - t0:.3f} s, decode {t2 - t1:.3f} s, faces {t3 - t2:.3f} s "
            f"({len(e)} edges, {len(faces)} faces), total {ours:.3f} s; ball pivoting "
            f"{t4 - t3:.3f} s; step {flops / 1e9:.2f} GFLOP, sampler {achieved / 1e9:.1f} GFLOP/s"
        )
    print(f"mfu_vs_matmul: {achieved / ref:.3f}")


if __name__ == "__main__":
    main()
