"""Train a T-Flow variant on the built store and score what issue 26 asks of it.

Reads `build/` as `dvc repro cache-latents` leaves it, trains with the given overrides (one
process), then prints, on the val split: edge / face F1 of sampled topology (synthetic and
real apart), also at other step counts (``--steps``); the same from the true latent noised
to the ``--denoise`` times (does the flow read z_t?); and unless ``--no-draws`` the share of
candidate pairs two noise draws decide differently and the per-token share of each block's
states. ``--eval-only`` scores an already trained ``--out``. Usage:

    .venv/bin/python scripts/tflow_probe.py --out /tmp/probe --set tflow.zt_readout=true \\
        --set tflow.train.max_steps=300
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
import yaml

from lato2.config import parse_params
from lato2.data.store import open_store
from lato2.flow.trained import load_flow
from lato2.nn.io import load_checked
from lato2.nn.token_share import block_token_shares
from lato2.tflow.evaluate import by_source, evaluate_meshes
from lato2.tflow.model import TFlow
from lato2.tflow.sample import sample_topology
from lato2.tflow.stage import train_tflow
from lato2.tvae.model import TVAE
from lato2.utils.threads import torch_threads


def _set(data: dict, key: str, value: str) -> None:
    *path, last = key.split(".")
    for p in path:
        data = data.setdefault(p, {})
    data[last] = yaml.safe_load(value)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--set", action="append", default=[], help="KEY=VALUE params override")
    ap.add_argument("--build", default="build")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--eval-only", action="store_true")
    ap.add_argument("--steps", type=int, nargs="*", default=[], help="also sample at these")
    ap.add_argument("--denoise", type=float, nargs="*", default=[0.05], help="one-step probes")
    ap.add_argument("--no-draws", action="store_true", help="skip the two-draw and share probe")
    a = ap.parse_args()
    raw = yaml.safe_load(Path("params.yaml").read_text())
    for kv in a.set:
        _set(raw, *kv.split("=", 1))
    params = parse_params(raw)
    b = Path(a.build)
    with torch_threads(a.threads):
        if not a.eval_only:
            train_tflow(b / "latents", b / "samples", b / "tvae", a.out, params)
        tflow, stats = load_flow(TFlow, a.out)
        tvae = load_checked(b / "tvae", TVAE)
        store = open_store(b / "samples")
        val = store.split_indices("val")
        res = evaluate_meshes(tflow, tvae, stats, store, val, params)
        out = {"sampled": by_source(res)}
        for steps in a.steps:
            more = evaluate_meshes(tflow, tvae, stats, store, val, params, steps=steps)
            out[f"sampled_{steps}"] = by_source(more)
        for t in a.denoise:
            den = evaluate_meshes(tflow, tvae, stats, store, val, params, denoise_t=t)
            out[f"denoise_{t:g}"] = by_source(den)
        if not a.no_draws:
            draws = _draws_and_shares(tflow, tvae, stats, store, val)
            out["draws_differ"], out["token_share"] = draws
    print(json.dumps(out, indent=1, sort_keys=True))


def _draws_and_shares(tflow, tvae, stats, store, val) -> tuple[float, list[float]]:  # noqa: ANN001
    """Share of candidate pairs whose thresholded weight differs between two seeds, and the
    mean per-block token share, over the val meshes."""
    thr = tflow.config.sketch_threshold
    diff, shares = [], []
    for i in val:
        item = store.get(int(i), keys=("vertices", "coarse_coords"))
        v, occ = np.asarray(item["vertices"], np.float32), np.asarray(item["coarse_coords"])
        s = [sample_topology(tflow, stats, v, occ, tflow.config.steps, 1.0, seed, item["id"], tvae)
             for seed in (0, 1)]  # fmt: skip
        if s[0].pair_probs is not None:
            diff.append(float(np.mean((s[0].pair_probs > thr) != (s[1].pair_probs > thr))))
        shares.append(
            block_token_shares(
                tflow.blocks,
                lambda v=v, occ=occ: sample_topology(tflow, stats, v, occ, 1, 1.0, 0, "x", tvae),
            )
        )
    return float(np.mean(diff)) if diff else float("nan"), np.mean(shares, 0).round(4).tolist()


if __name__ == "__main__":
    torch.set_grad_enabled(True)
    main()
