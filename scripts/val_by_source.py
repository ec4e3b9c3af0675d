"""Val scores of the trained V-VAE and T-VAE, split into real and synthetic meshes.

The issues' quality goals are stated on real meshes; the stages' scores.json average the
whole val split (real + synthetic). Usage, after `dvc repro`:

    .venv/bin/python scripts/val_by_source.py [--store build/samples] [--split val]
"""

from __future__ import annotations

import argparse
import json

from lato2.config import load_params
from lato2.config.data import SYNTHETIC_ID_PREFIX
from lato2.data.store import open_store
from lato2.nn.io import load_model
from lato2.tvae import evaluate as tvae_eval
from lato2.tvae.stage import load_tvae
from lato2.utils.threads import torch_threads
from lato2.vvae import evaluate as vvae_eval


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", default="build/samples")
    ap.add_argument("--vvae", default="build/vvae")
    ap.add_argument("--tvae", default="build/tvae")
    ap.add_argument("--split", default="val")
    ap.add_argument("--params", default="params.yaml")
    a = ap.parse_args()
    store, params = open_store(a.store), load_params(a.params)
    idx = store.indices(a.split).tolist()
    groups = {
        "real": [i for i in idx if not store.ids[i].startswith(SYNTHETIC_ID_PREFIX)],
        "synthetic": [i for i in idx if store.ids[i].startswith(SYNTHETIC_ID_PREFIX)],
    }
    out: dict[str, dict] = {}
    with torch_threads(1):
        vvae, tvae = load_model(a.vvae, "model"), load_tvae(a.tvae)
        for name, ids in groups.items():
            if not ids:
                continue
            out[f"vvae_{name}"] = vvae_eval.mean_scores(vvae_eval.evaluate_meshes(vvae, store, ids))
            out[f"tvae_{name}"] = tvae_eval.mean_scores(
                tvae_eval.evaluate_meshes(tvae, store, ids, params)
            )
    print(json.dumps(out, indent=1, sort_keys=True))


if __name__ == "__main__":
    main()
