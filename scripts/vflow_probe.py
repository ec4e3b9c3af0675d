"""Does a trained V-Flow read its condition and keep its tokens apart? Val-split probes.

For each val mesh and t in {0.3, 0.6, 0.9} (fixed noise per mesh and t), the flow loss with
the mesh's own condition, another val mesh's, and the null token, beside v = 0 and the best
v = a z_t per mesh and t (an oracle no-model floor); and the per-token share
of each block's states (`lato2.nn.token_share`) at t = 0.6. Usage, after training:

    .venv/bin/python scripts/vflow_probe.py --vflow build/vflow --latents build/latents
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from lato2.data.latents import open_latents
from lato2.data.store import open_store
from lato2.flow import flow_loss, interpolate, velocity_target
from lato2.flow.trained import load_flow
from lato2.nn.token_share import block_token_shares
from lato2.sparse import padding_of
from lato2.vflow.data import collate_vflow, vflow_mesh
from lato2.vflow.loss import condition_subset
from lato2.vflow.model import VFlow

TIMES = (0.3, 0.6, 0.9)


@torch.no_grad()
def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vflow", default="build/vflow")
    ap.add_argument("--latents", default="build/latents")
    ap.add_argument("--store", default="build/samples")
    a = ap.parse_args()
    torch.set_num_threads(1)
    model, _ = load_flow(VFlow, a.vflow)
    model.eval()
    c = model.config
    store, latents = open_store(a.store), open_latents(a.latents)
    meshes = [vflow_mesh(store, latents, int(i)) for i in store.split_indices("val")]
    losses: dict[str, list[float]] = {"own": [], "other": [], "null": [], "zero": [], "linear": []}
    shares = []
    for j, m in enumerate(meshes):
        own, other = collate_vflow([m], c.latent_res), collate_vflow([meshes[j - 1]], c.latent_res)
        for t in TIMES:
            g = torch.Generator().manual_seed(1000 * j + int(100 * t))
            eps = torch.randn(own.z.feats.shape, generator=g)
            tt = torch.tensor([t])
            z_t = own.z.replace(interpolate(own.z.feats, eps, tt, own.z.coords[:, 0].long()))
            target = velocity_target(own.z.feats, eps)
            for name, cond in (("own", own), ("other", other)):
                pts, nrm = condition_subset(
                    cond.points, cond.normals, cond.counts, c.cond_points, 0.0, g
                )
                v = model(z_t, tt, own.num_vertices, pts, nrm if c.cond_normals else None)
                losses[name].append(float(flow_loss(v, target)))
                if name == "own" and t == 0.6:
                    valid = padding_of(z_t).valid
                    args = (z_t, tt, own.num_vertices, pts, nrm if c.cond_normals else None)
                    shares.append(block_token_shares(model.blocks, lambda a=args: model(*a), valid))
            losses["null"].append(float(flow_loss(model(z_t, tt, own.num_vertices), target)))
            losses["zero"].append(float(flow_loss(0 * target, target)))
            # the best v = a z_t for this mesh and t: a no-model floor a flow must beat
            a_t = float((target * z_t.feats).sum() / z_t.feats.square().sum())
            losses["linear"].append(float(flow_loss(a_t * z_t.feats, target)))
    out = {k: float(np.mean(v)) for k, v in losses.items()}
    out["token_share"] = np.mean(shares, 0).round(4).tolist()
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
