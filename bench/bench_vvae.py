"""V-VAE train steps/s and peak memory at the default params, on a sample store.

    python bench/bench_vvae.py --store build/samples [--steps 5] [--params params.yaml]

Prints steps/s of full training steps (forward, loss, backward, AdamW) on train-split batches
of ``vvae.train.batch_size``, the peak resident memory of this process (CPU) or the peak CUDA
memory, and, as a reference measured in the same run, this machine's fp32 matmul GFLOP/s.
"""

from __future__ import annotations

import argparse
import resource
import time

import torch

from lato2.config import load_params
from lato2.data import open_store
from lato2.data.dataset import collate
from lato2.vvae.batch import model_inputs, subsample_points, train_dataset
from lato2.vvae.loss import vvae_loss
from lato2.vvae.model import VVAE


def matmul_gflops(n: int = 1024, reps: int = 5) -> float:
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    t0 = time.perf_counter()
    for _ in range(reps):
        a @ b
    return 2 * n**3 * reps / (time.perf_counter() - t0) / 1e9


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--store", default="build/samples")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--steps", type=int, default=5)
    args = ap.parse_args()
    p = load_params(args.params)
    if p.vvae.num_threads:  # the stage's thread count (lato2.utils.threads)
        torch.set_num_threads(p.vvae.num_threads)
    dev = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    store = open_store(args.store)
    ds = train_dataset(store, p.data.use_synthetic)
    bs = p.vvae.train.batch_size
    torch.manual_seed(0)
    model = VVAE(p.vvae, p.grid.fine_res, p.grid.latent_res).to(dev)
    opt = torch.optim.AdamW(model.parameters(), lr=p.vvae.train.lr)
    g = torch.Generator().manual_seed(0)

    def step() -> None:
        idx = torch.randint(len(ds), (bs,), generator=g).tolist()
        batch = subsample_points(collate([ds[i] for i in idx]), p.vvae.train_points)  # as the stage
        kw, t = model_inputs(
            {k: v.to(dev) if torch.is_tensor(v) else v for k, v in batch.items()}, p.grid.fine_res
        )
        loss, _ = vvae_loss(model(**kw, targets=t), t, p.vvae)
        opt.zero_grad()
        loss.backward()
        opt.step()

    step()  # warm-up
    if dev.type == "cuda":
        torch.cuda.synchronize()
        torch.cuda.reset_peak_memory_stats()
    t0 = time.perf_counter()
    for _ in range(args.steps):
        step()
    if dev.type == "cuda":
        torch.cuda.synchronize()
    sps = args.steps / (time.perf_counter() - t0)
    n_params = sum(q.numel() for q in model.parameters())
    print(f"device {dev}, threads {torch.get_num_threads()}, params {n_params}, batch {bs}")
    print(f"train steps/s {sps:.3f} ({1 / sps:.2f} s/step, {args.steps} steps)")
    if dev.type == "cuda":
        print(f"peak CUDA memory {torch.cuda.max_memory_allocated() / 2**20:.0f} MiB")
    else:
        print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")
    print(f"reference fp32 matmul {matmul_gflops():.1f} GFLOP/s")


if __name__ == "__main__":
    main()
