"""Per-level free decoding of a trained V-VAE: kept vs true cells, precision and recall.

Where the decoded vertex set goes wrong: each level's survivors (thresholds as calibrated
in the model) against the true cells at that resolution, averaged over a split's meshes.
Usage, after `dvc repro`:

    .venv/bin/python scripts/vvae_free_levels.py [--model build/vvae] [--store build/samples]
        [--split val]
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from lato2.data.dataset import as_tensors, collate
from lato2.data.store import open_store
from lato2.nn.io import load_checked
from lato2.vvae.batch import EVAL_KEYS, model_inputs
from lato2.vvae.model import VVAE


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="build/vvae")
    ap.add_argument("--store", default="build/samples")
    ap.add_argument("--split", default="val")
    a = ap.parse_args()
    torch.set_num_threads(1)
    store, model = open_store(a.store), load_checked(a.model, VVAE).eval()
    rows: dict[int, list[tuple[float, ...]]] = {}
    with torch.no_grad():
        for i in store.indices(a.split):
            item = store.get(int(i), keys=EVAL_KEYS)
            kw, _ = model_inputs(collate([as_tensors(item)]), model.fine_res)
            fine = np.asarray(item["fine_coords"], np.int64)
            for lv in model(**kw).decoded.levels:
                true = set(map(tuple, np.unique(fine // (model.fine_res // lv.res), axis=0)))
                kept = set(map(tuple, lv.coords[lv.keep][:, 1:].tolist()))
                hit = len(true & kept)
                rows.setdefault(lv.res, []).append(
                    (len(kept), len(true), hit / max(len(kept), 1), hit / max(len(true), 1))
                )
    for res, r in rows.items():
        kept, true, p, rec = np.mean(np.array(r), axis=0)
        print(f"{res}^3: kept {kept:.0f} true {true:.0f} precision {p:.3f} recall {rec:.3f}")


if __name__ == "__main__":
    main()
