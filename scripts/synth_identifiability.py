"""How much of a synthetic folder's connectivity its vertices alone determine.

For each mesh of a `lato2 synth` folder: every vertex's 32 nearest candidates with the
T-Flow's position-only pair features (`lato2.tflow.pair_geometry.pair_features`), a
per-pair MLP on those features trained with BCE on three quarters of the meshes (at most
1,024 vertices each, as the T-Flow trains), and the edge F1 of its thresholded, symmetrised
pair probabilities on the other quarter (every 4th mesh by id), by recipe group and by
the share of sheared quads (`lato2.synth.checks.sheared_quad_share`). No T-VAE and no
flow: the reference a T-Flow with ground-truth vertices must beat, and an estimate of
what the vertices leave open. Usage:

    .venv/bin/python scripts/synth_identifiability.py build/synth [--steps 500]
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from lato2.mesh.obj import load_obj
from lato2.synth.checks import sheared_quad_share
from lato2.tflow.pair_geometry import NUM_PAIR_FEATURES, pair_features

K = 32


def mesh_pairs(path: Path) -> dict:
    mesh = load_obj(path)
    v = torch.tensor(mesh.vertices, dtype=torch.float32)
    n, k = len(v), min(K, len(v) - 1)
    d = torch.cdist(v, v)
    d.fill_diagonal_(float("inf"))
    dist, nbr = d.topk(k, largest=False)
    ok = torch.ones(n, k, dtype=torch.bool)
    feats = pair_features(v[None], nbr[None], ok[None], dist[None, :, :3].mean(-1))[0]
    e = torch.as_tensor(mesh.edges(), dtype=torch.long)
    keys = torch.cat([e[:, 0] * n + e[:, 1], e[:, 1] * n + e[:, 0]])
    rows = torch.arange(n)[:, None].expand_as(nbr)
    labels = torch.isin(rows * n + nbr, keys).float()
    return {"n": n, "nbr": nbr, "feats": feats, "labels": labels, "edges": e,
            "sheared": sheared_quad_share(mesh)}  # fmt: skip


def edge_f1(m: dict, logits: torch.Tensor) -> float:
    """F1 of the pairs whose mean probability over both directions exceeds 0.5."""
    n, nbr = m["n"], m["nbr"]
    i = torch.arange(n)[:, None].expand_as(nbr)
    key = (torch.minimum(i, nbr) * n + torch.maximum(i, nbr)).reshape(-1)
    u, inv = torch.unique(key, return_inverse=True)
    p = torch.zeros(len(u)).index_add_(0, inv, torch.sigmoid(logits).reshape(-1))
    c = torch.zeros(len(u)).index_add_(0, inv, torch.ones(len(key)))
    pred = set(u[p / c > 0.5].tolist())
    e = m["edges"]
    truth = set((torch.minimum(e[:, 0], e[:, 1]) * n + torch.maximum(e[:, 0], e[:, 1])).tolist())
    tp = len(pred & truth)
    prec, rec = tp / max(len(pred), 1), tp / max(len(truth), 1)
    return 2 * prec * rec / max(prec + rec, 1e-9)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("synth", type=Path)
    ap.add_argument("--steps", type=int, default=500)
    a = ap.parse_args()
    torch.manual_seed(0)
    recipes = {r["id"]: r["source"] for r in csv.DictReader(open(a.synth / "manifest.csv"))}
    meshes = {mid: mesh_pairs(a.synth / "meshes" / f"{mid}.obj") for mid in sorted(recipes)}
    ids = sorted(meshes)
    held = ids[::4]
    train = [meshes[i] for i in ids if i not in held and meshes[i]["n"] <= 1024]
    net = nn.Sequential(
        nn.Linear(NUM_PAIR_FEATURES, 128), nn.ReLU(), nn.Linear(128, 128), nn.ReLU(),
        nn.Linear(128, 1),
    )  # fmt: skip
    opt = torch.optim.AdamW(net.parameters(), 2e-3, weight_decay=0.0)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, 2e-3, total_steps=a.steps, pct_start=0.1)
    g = torch.Generator().manual_seed(0)
    for _ in range(a.steps):
        loss = sum(
            F.binary_cross_entropy_with_logits(net(m["feats"]).squeeze(-1), m["labels"])
            for m in (train[j] for j in torch.randint(len(train), (2,), generator=g).tolist())
        ) / 2  # fmt: skip
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    groups: dict[str, list[float]] = {}
    with torch.no_grad():
        for mid in held:
            m, s = meshes[mid], recipes[mid]
            f1 = edge_f1(m, net(m["feats"]).squeeze(-1))
            kind = ("twist" if "twist" in s else "no twist") + (
                ", triangulated" if "|tri" in s else ""
            )
            shear = "sheared quads > 10%" if m["sheared"] > 0.1 else "sheared quads <= 10%"
            for key in ("all", kind, shear):
                groups.setdefault(key, []).append(f1)
    print(f"{a.synth}: {len(train)} train meshes, {len(held)} held out, {a.steps} steps")
    for key, vals in sorted(groups.items()):
        print(f"  {key:28s} {len(vals):3d} meshes  edge F1 {np.mean(vals):.3f}")


if __name__ == "__main__":
    main()
