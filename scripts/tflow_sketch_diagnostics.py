"""What the T-Flow's sketch parametrisation can reach, on the val meshes of a store.

Per val mesh (up to --max-vertices), the T-VAE decodes, scored by edge F1 against the truth:
- ``mean``: the posterior mean (what eval-tvae scores);
- ``sketch``: only its offset-sketch part, ``enc``: only the encoder's learned part;
- ``basis``: the basis of the true neighbours among the ``pair_k`` nearest (the sketch flow's
  data latent, `lato2.tflow.basis`);
and with ``--tflow``, the flow's sample with its last step's pair weights soft (``soft``) or
thresholded at each of ``--thresholds``.

    python scripts/tflow_sketch_diagnostics.py [--store build/samples] [--tvae build/tvae]
        [--tflow build/tflow] [--thresholds 0.5 0.4 0.3 0.2] [--steps N]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from lato2.data.store import open_store
from lato2.flow import generator_for, noise_like, sample
from lato2.flow.trained import load_flow
from lato2.metrics.sets import set_prf
from lato2.nn.io import load_checked
from lato2.nn.masks import AdjacencyMask
from lato2.tflow.basis import basis_args, latent_basis, neighbour_labels
from lato2.tflow.model import TFlow
from lato2.tflow.occupancy import occupancy_grid
from lato2.tvae.batch import collate_meshes
from lato2.tvae.model import TVAE


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", type=Path, default=Path("build/samples"))
    ap.add_argument("--tvae", type=Path, default=Path("build/tvae"))
    ap.add_argument("--tflow", type=Path, default=None)
    ap.add_argument("--pair-k", type=int, default=32)
    ap.add_argument("--max-vertices", type=int, default=1100)
    ap.add_argument("--thresholds", type=float, nargs="+", default=[0.5, 0.4, 0.3, 0.2])
    ap.add_argument("--steps", type=int, default=None, help="sampler steps (default: the flow's)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    store, tvae = open_store(args.store), load_checked(args.tvae, TVAE).eval()
    flow = stats = None
    if args.tflow is not None:
        flow, stats = load_flow(TFlow, args.tflow)
        flow.eval()
    dim = tvae.config.latent_dim
    rows: dict[str, list[float]] = {}
    for i in store.split_indices("val"):
        it = store.get(int(i), keys=("vertices", "edges", "coarse_coords"))
        v, e = np.asarray(it["vertices"], np.float32), np.asarray(it["edges"])
        if len(v) > args.max_vertices:
            continue
        b = collate_meshes([(v, e)])

        def f1(z: torch.Tensor, v: np.ndarray = v, e: np.ndarray = e) -> float:
            return set_prf(tvae.decode_edges(v, z).edges.numpy(), e).f1

        with torch.no_grad():
            frame = tvae.sketch_frame(b)
            mu = tvae.encode(b, frame)[0][0]
            sk = tvae.sketch.encode(frame, AdjacencyMask(b.edges, 1, len(v)))[0]
            raw = latent_basis(tvae, b.coords, b.valid, np.zeros(dim), np.ones(dim), args.pair_k)
            y = neighbour_labels(raw.nbr, raw.ok, [e])
            got = {
                "mean": f1(mu),
                "sketch": f1(sk),
                "enc": f1(mu - sk),
                "basis": f1(raw.latent(y)[0]),
            }
            if flow is not None and stats is not None:
                got.update(_flow_rows(flow, stats, tvae, it, v, f1, args))
        for k, x in got.items():
            rows.setdefault(k, []).append(x)
        print(len(v), {k: round(x, 3) for k, x in got.items()}, flush=True)
    n = len(next(iter(rows.values())))
    print(
        f"mean edge F1 over {n} val meshes:",
        {k: round(float(np.mean(x)), 4) for k, x in rows.items()},
    )


def _flow_rows(flow, stats, tvae, it, v, f1, args) -> dict[str, float]:  # noqa: ANN001
    cfg = flow.config
    x, valid = torch.from_numpy(v)[None], torch.ones(1, len(v), dtype=torch.bool)
    cells = torch.as_tensor(np.asarray(it["coarse_coords"]), dtype=torch.long)
    occ, drop = occupancy_grid([cells], cfg.cg_res), torch.zeros(1, dtype=torch.bool)
    b = latent_basis(tvae, x, valid, stats.mean, stats.std, **basis_args(cfg))
    last = []

    def vel(z: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        out = flow(z, t.reshape(1), x, valid, occ, drop, b, details=True)
        last[:] = [out]
        return out.v

    key = str(it["id"])  # the noise of eval-tflow for this mesh
    z = sample(
        vel, noise_like((1, len(v), cfg.latent_dim), generator_for(0, "tflow", key)), cfg.steps
    )
    p = torch.sigmoid(last[0].logits) * b.ok
    mean, std = torch.as_tensor(stats.mean), torch.as_tensor(stats.std)
    out = {"soft": f1(z[0] * std + mean)}
    for t in args.thresholds:
        out[f"thr{t}"] = f1(b.latent((p > t).float())[0] * std + mean)
    return out


if __name__ == "__main__":
    main()
