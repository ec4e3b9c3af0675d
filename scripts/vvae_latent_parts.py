"""How much of the V-VAE's posterior mean is its `VertexPool` sketch, on val meshes.

Per val mesh (the first --count), the vertex F1 (decoded fine cells against the true ones)
of decoding the full mean, its VertexPool part alone and its encoder part alone. This is the
question a sketch parametrisation of the V-Flow (as the T-Flow's, `lato2/tflow/basis.py`)
would have to answer first.

    python scripts/vvae_latent_parts.py [--store build/samples] [--vvae build/vvae] [--count 8]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from lato2.data.dataset import as_tensors, collate
from lato2.data.store import open_store
from lato2.metrics.sets import set_prf
from lato2.nn.io import load_checked
from lato2.vvae.batch import TRAIN_KEYS, model_inputs
from lato2.vvae.model import VVAE, decoded_vertices


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", type=Path, default=Path("build/samples"))
    ap.add_argument("--vvae", type=Path, default=Path("build/vvae"))
    ap.add_argument("--count", type=int, default=8)
    args = ap.parse_args()
    torch.set_num_threads(1)
    store, m = open_store(args.store), load_checked(args.vvae, VVAE).eval()
    if m.vertex_pool is None:
        raise SystemExit("this V-VAE has no VertexPool sketch")
    rows = []
    for i in store.split_indices("val")[: args.count]:
        item = store.get(int(i), keys=TRAIN_KEYS)
        gt = np.asarray(item["fine_coords"])
        kw, _ = model_inputs(collate([as_tensors(item)]), m.fine_res)
        with torch.no_grad():
            mu = m.encode(**kw).mu
            pool, m.vertex_pool = m.vertex_pool, None
            try:
                enc = m.encode(**kw).mu  # the same encoder without the pool's sum
            finally:
                m.vertex_pool = pool
            scores = []
            for z in (mu, mu.replace(mu.feats - enc.feats), enc):
                cells, _ = decoded_vertices(m.decode(z), m.fine_res)[0]
                scores.append(set_prf(cells, gt, canonical=False).f1)
        rows.append(scores)
        print(
            f"{len(gt)} vertices: mean {scores[0]:.3f} sketch {scores[1]:.3f} enc {scores[2]:.3f}"
        )
    r = np.mean(rows, 0)
    print(f"mean vertex F1 over {len(rows)}: mean {r[0]:.3f} sketch {r[1]:.3f} enc {r[2]:.3f}")


if __name__ == "__main__":
    main()
