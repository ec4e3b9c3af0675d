"""All-pairs edge decoding: the factorised edge head against a naive concatenate-then-MLP.

Both score every pair i<j of one mesh with the same weights and threshold, from the same
decoder states ``h`` (random here: the decoder transformer costs the same for both and is
not timed). The naive path builds ``[h_i; h_j]`` and ``[h_j; h_i]`` per pair and runs the
full MLP; above ``--naive-full-max`` vertices it is timed on a uniform sample of pairs and
extrapolated linearly to all N(N-1)/2 pairs (per-pair cost is constant).

    python bench/bench_pairs.py            # last line: speedup_vs_naive: X.XX (N=4096)
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import torch

from lato2.config.tvae import TVAEConfig
from lato2.tvae.edge_head import EdgeHead
from lato2.tvae.pairs import decode_all_pairs, decode_pairs


@torch.no_grad()
def naive_all_pairs(head: EdgeHead, h: torch.Tensor, threshold: float, chunk: int) -> int:
    """Every pair i<j through `EdgeHead.naive_logits`, row strips of <= chunk pairs."""
    n, kept, r0 = h.shape[0], 0, 0
    while r0 < n - 1:
        r1 = min(n - 1, r0 + max(1, chunk // (n - r0 - 1)))
        i, j = torch.triu_indices(r1 - r0, n - r0, offset=1)
        a, b = i + r0, j + r0
        kept += int((torch.sigmoid(head.naive_logits(h, a, b)) >= threshold).sum())
        r0 = r1
    return kept


@torch.no_grad()
def naive_sample(head: EdgeHead, h: torch.Tensor, pairs: torch.Tensor, chunk: int) -> None:
    for s in range(0, len(pairs), chunk):
        c = pairs[s : s + chunk]
        torch.sigmoid(head.naive_logits(h, c[:, 0], c[:, 1]))


def timed(fn: Callable[..., object], *args: object) -> float:
    t = time.perf_counter()
    fn(*args)
    return time.perf_counter() - t


@torch.no_grad()
def main() -> None:
    cfg = TVAEConfig()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1024, 4096, 16384])
    ap.add_argument("--width", type=int, default=cfg.width, help="decoder width (h size)")
    ap.add_argument("--hidden", type=int, default=cfg.edge_hidden)
    ap.add_argument("--depth", type=int, default=cfg.edge_depth)
    ap.add_argument("--chunk", type=int, default=cfg.chunk_size)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (shared CPU: 1)")
    ap.add_argument("--naive-full-max", type=int, default=4096)
    ap.add_argument("--naive-sample", type=int, default=400_000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    head = EdgeHead(args.width, args.hidden, args.depth).eval()
    # like a trained head, keep few pairs above threshold (~3N edges, not half of N^2/2)
    head.out.bias.fill_(-4.0)
    threshold = 0.5
    print(
        f"edge head: width {args.width}, hidden {args.hidden}, depth {args.depth}; "
        f"chunk {args.chunk}; threads {args.threads}; threshold {threshold}"
    )
    print(f"{'N':>6} {'pairs':>12} {'factorised_s':>13} {'naive_s':>10} {'speedup':>8}  naive")
    speedups: dict[int, float] = {}
    for n in args.sizes:
        g = torch.Generator().manual_seed(args.seed + n)
        h = torch.randn(n, args.width, generator=g)
        total = n * (n - 1) // 2
        t_fact = timed(decode_all_pairs, head, h, threshold, args.chunk)
        # same numbers from both paths (checked on a sample of pairs)
        pairs = torch.randint(n, (min(args.naive_sample, total), 2), generator=g)
        pairs = torch.sort(pairs[pairs[:, 0] != pairs[:, 1]], dim=1).values.unique(dim=0)
        fact = decode_pairs(head, h, pairs, threshold=1e-12, chunk_size=args.chunk).probs
        ref = torch.sigmoid(head.naive_logits(h, pairs[:, 0], pairs[:, 1]))
        err = float((fact - ref).abs().max())
        if n <= args.naive_full_max:
            t_naive, how = timed(naive_all_pairs, head, h, threshold, args.chunk), "full"
        else:
            t_s = timed(naive_sample, head, h, pairs, args.chunk)
            t_naive, how = t_s * total / len(pairs), f"extrapolated from {len(pairs)} pairs"
        speedups[n] = t_naive / t_fact
        print(
            f"{n:>6} {total:>12} {t_fact:>13.3f} {t_naive:>10.3f} {speedups[n]:>8.2f}  {how}; max|dp| {err:.1e}"
        )
    if 4096 in speedups:
        print(f"speedup_vs_naive: {speedups[4096]:.2f}")


if __name__ == "__main__":
    main()
