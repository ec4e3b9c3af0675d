"""Sparse submanifold conv against dense ``conv3d`` on the same grid, measured in the same run.

The voxel set is a thick spherical shell in a ``res``^3 grid (default 128^3, ~5% occupied, a
surface-like set as the V-VAE sees). For each channel width, both sparse algorithms
(``gather_scatter``, ``im2col``) and the dense ``conv3d`` (padding 1, on the zero-filled grid)
are timed forward and forward+backward. Achieved FLOP/s of the sparse conv counts only real
work, ``2 * nnz_pairs * C_in * C_out`` (x3 with backward), and is reported as a ratio to a
large ``torch.matmul`` measured in the same run. Each case runs in a fresh process so its peak
memory (``ru_maxrss`` growth on CPU, ``max_memory_allocated`` on CUDA) is its own.

    python bench/bench_sparse_conv.py [--res 128] [--thickness 3.2] [--channels 32 64]
                                      [--repeats 3] [--threads N] [--device cpu|cuda]

The last line printed is ``speedup_vs_dense: X.XX``: dense / sparse forward+backward time at
the first channel width, for the faster sparse algorithm.
"""

from __future__ import annotations

import argparse
import resource
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context

import torch
import torch.nn.functional as F

from lato2.sparse import SparseTensor, subm_conv3d, subm_kernel_map
from lato2.sparse.testing import shell_coords

ALGOS = ("gather_scatter", "im2col")


@dataclass(frozen=True)
class Case:
    kind: str  # "dense" or a sparse algo
    channels: int
    backward: bool
    res: int
    thickness: float
    repeats: int
    threads: int
    device: str


@dataclass(frozen=True)
class Result:
    seconds: float
    peak_mb: float
    pairs: int
    voxels: int
    map_s: float


def _sync(device: str) -> None:
    if device == "cuda":
        torch.cuda.synchronize()


def _best(fn: Callable[[], object], repeats: int, device: str) -> float:
    times = []
    for _ in range(repeats):
        _sync(device)
        t0 = time.perf_counter()
        fn()
        _sync(device)
        times.append(time.perf_counter() - t0)
    return min(times)


def _peak_mb(device: str) -> float:
    if device == "cuda":
        return torch.cuda.max_memory_allocated() / 2**20
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: KiB


def run_case(case: Case) -> Result:
    """One measurement, meant to run in its own process."""
    torch.set_num_threads(case.threads)
    dev, c = case.device, case.channels
    g = torch.Generator().manual_seed(0)
    ijk = shell_coords(case.res, case.thickness)
    coords = torch.cat([torch.zeros(len(ijk), 1, dtype=torch.int64), ijk], 1).to(dev)
    feats = torch.randn(len(ijk), c, generator=g).to(dev)
    weight = (torch.randn(27, c, c, generator=g) / (27 * c) ** 0.5).to(dev)
    weight.requires_grad_(case.backward)  # both sides also compute the weight gradient
    x = SparseTensor(coords, feats, case.res, 1)
    t0 = time.perf_counter()
    pairs = subm_kernel_map(x).num_pairs
    map_s = time.perf_counter() - t0
    if case.kind == "dense":
        dense_in = x.to_dense()
        dense_w = weight.detach().reshape(3, 3, 3, c, c).permute(4, 3, 0, 1, 2).contiguous()
        dense_w.requires_grad_(case.backward)
        del x

        def op_in() -> torch.Tensor:
            return dense_in

        def op(inp: torch.Tensor) -> torch.Tensor:
            return F.conv3d(inp, dense_w, padding=1)
    else:

        def op_in() -> torch.Tensor:
            return feats

        def op(inp: torch.Tensor) -> torch.Tensor:
            return subm_conv3d(x.replace(inp), weight, algo=case.kind).feats

    def step() -> None:
        inp = op_in()
        if case.backward:
            inp = inp.detach().requires_grad_(True)
            out = op(inp)
            out.backward(torch.ones_like(out))
        else:
            with torch.no_grad():
                op(inp)

    if dev == "cuda":
        torch.cuda.reset_peak_memory_stats()
    base = _peak_mb(dev) if dev != "cuda" else torch.cuda.memory_allocated() / 2**20
    step()  # warm-up; its peak is the case's working memory
    peak = _peak_mb(dev) - base
    seconds = _best(step, case.repeats, dev)
    return Result(seconds, peak, pairs, len(ijk), map_s)


def matmul_flops(n: int, repeats: int, threads: int, device: str) -> float:
    torch.set_num_threads(threads)
    a, b = torch.randn(n, n, device=device), torch.randn(n, n, device=device)
    a @ b
    return 2 * n**3 / _best(lambda: a @ b, repeats, device)


def _in_fresh_process(case: Case) -> Result:
    with ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn")) as ex:
        return ex.submit(run_case, case).result()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=128)
    ap.add_argument("--thickness", type=float, default=3.2)
    ap.add_argument("--channels", type=int, nargs="+", default=[32, 64])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=torch.get_num_threads())
    ap.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    args = ap.parse_args()

    peak = matmul_flops(
        2048 if args.device == "cpu" else 8192, args.repeats, args.threads, args.device
    )
    print(f"device: {args.device} threads: {args.threads} torch: {torch.__version__}")
    print(f"matmul_gflops: {peak / 1e9:.1f}")
    speedup = None
    for c in args.channels:
        for backward in (False, True):
            tag = "fwd+bwd" if backward else "fwd"
            mult = 3 if backward else 1
            res: dict[str, Result] = {}
            for kind in (*ALGOS, "dense"):
                case = Case(
                    kind,
                    c,
                    backward,
                    args.res,
                    args.thickness,
                    args.repeats,
                    args.threads,
                    args.device,
                )
                res[kind] = r = _in_fresh_process(case)
                flops = mult * 2 * (r.pairs if kind != "dense" else 27 * args.res**3) * c * c
                print(
                    f"C={c} {tag:7s} {kind:14s} time_s: {r.seconds:.4f} "
                    f"gflops: {flops / r.seconds / 1e9:.1f} "
                    f"of_matmul: {flops / r.seconds / peak:.3f} peak_mb: {r.peak_mb:.0f}"
                )
            r = res["gather_scatter"]
            occupancy = r.voxels / args.res**3
            print(
                f"C={c} voxels: {r.voxels} occupancy: {occupancy:.4f} pairs: {r.pairs} "
                f"pairs_per_voxel: {r.pairs / r.voxels:.2f} map_build_s: {r.map_s:.4f}"
            )
            fastest = min(ALGOS, key=lambda a: res[a].seconds)
            ratio = res["dense"].seconds / res[fastest].seconds
            print(f"C={c} {tag} fastest: {fastest} speedup_vs_dense: {ratio:.2f}")
            if speedup is None and backward:
                speedup = ratio
    print(f"speedup_vs_dense: {speedup:.2f}")


if __name__ == "__main__":
    main()
