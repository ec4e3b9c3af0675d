"""Per-level teacher-forced val AUC of a V-VAE while it trains: which decoder level learns when.

A diagnostic, not a stage: a plain AdamW loop (lr 3e-3, clip 1, batch 2, 4096 points per
mesh, the focal prune losses only) that prints the prune-logit AUC of every level on 8 val
meshes every 50 steps. ``--oracle`` replaces the encoder by a learned linear map of each
latent cell's true sub-cell occupancy (the targets), so the latent holds everything and only
the decoder is measured. Usage, after `dvc repro` (or `lato2 sample`):

    .venv/bin/python scripts/vvae_level_auc.py [--store build/samples] [--steps 300]
        [--oracle] [vvae.KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import time

import torch
import yaml

from lato2.config import parse_params
from lato2.data.dataset import MeshDataset, collate
from lato2.data.store import open_store
from lato2.nn.losses import asymmetric_focal_loss
from lato2.sparse import SparseTensor
from lato2.sparse.tensor import voxel_keys
from lato2.vvae.batch import TRAIN_KEYS, model_inputs, subsample_points
from lato2.vvae.model import VVAE, Posterior


def auc(logits: torch.Tensor, labels: torch.Tensor) -> float:
    """Rank AUC (ties broken by order; enough for a diagnostic)."""
    order = torch.argsort(logits)
    rank = torch.empty_like(order)
    rank[order] = torch.arange(len(order))
    pos = labels.bool()
    n1, n0 = int(pos.sum()), int((~pos).sum())
    if n1 == 0 or n0 == 0:
        return float("nan")
    return float((rank[pos].double().sum() - n1 * (n1 - 1) / 2) / (n1 * n0))


class OracleVVAE(VVAE):
    """A VVAE whose latent mean is ``Linear(occupancy of the latent cell's sub-cells)``."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)
        sub = (self.fine_res // self.latent_res) ** 3
        self.oracle = torch.nn.Linear(sub, self.config.latent_channels)
        self.targets = None

    def encode(self, points, normals, vdf, points_batch, batch_size, support=None, vdf_mode=None):
        assert support is not None and self.targets is not None
        keys, order = torch.sort(voxel_keys(support, self.latent_res))
        fine = self.targets.coords
        s = self.fine_res // self.latent_res
        cell = torch.cat([fine[:, :1], fine[:, 1:] // s], 1)
        local = fine[:, 1:] % s
        row = torch.searchsorted(keys, voxel_keys(cell, self.latent_res))
        occ = torch.zeros(keys.numel(), s**3)
        occ[row, (local[:, 0] * s + local[:, 1]) * s + local[:, 2]] = 1.0
        mu = SparseTensor(support[order], self.oracle(occ), self.latent_res)
        return Posterior(mu, torch.full_like(mu.feats, -30.0))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", default="build/samples")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--oracle", action="store_true")
    ap.add_argument("overrides", nargs="*", help="dotted KEY=VALUE into params")
    a = ap.parse_args()
    raw = yaml.safe_load(open(a.params))
    for item in a.overrides:
        key, value = item.split("=", 1)
        node, *path = raw, *key.split(".")
        for part in path[:-1]:
            node = node[part]
        node[path[-1]] = yaml.safe_load(value)
    params = parse_params(raw, a.params)
    cfg, fine = params.vvae, params.grid.fine_res
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cls = OracleVVAE if a.oracle else VVAE
    model = cls(cfg, fine, params.grid.latent_res)
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3, weight_decay=0.0)
    store = open_store(a.store)
    train = MeshDataset(store, split="train", keys=TRAIN_KEYS)
    val = collate([MeshDataset(store, split="val", keys=TRAIN_KEYS)[i] for i in range(8)])
    g, t0 = torch.Generator().manual_seed(0), time.time()
    for step in range(1, a.steps + 1):
        idx = torch.randint(len(train), (2,), generator=g).tolist()
        kw, tg = model_inputs(subsample_points(collate([train[i] for i in idx]), 4096), fine)
        model.targets = tg
        out = model(**kw, targets=tg)
        loss = sum(
            asymmetric_focal_loss(lv.logits, lv.labels, 4.0, 1.0, 0.05) for lv in out.decoded.levels
        )
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        if step % 50 == 0 or step == a.steps:
            model.eval()
            with torch.no_grad():
                kw, tg = model_inputs(val, fine)
                model.targets = tg
                levels = model(**kw, targets=tg).decoded.levels
            model.train()
            print(
                f"step {step} {time.time() - t0:.0f}s "
                + " ".join(f"{lv.res}^3 {auc(lv.logits, lv.labels):.3f}" for lv in levels),
                flush=True,
            )


if __name__ == "__main__":
    main()
