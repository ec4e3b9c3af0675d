"""Stage logic of `lato2 cache-latents` (the command only parses options).

Per mesh of every split, in store order: the V-VAE posterior mean on its latent support
(``latents.vvae_support``: by default the cells of the stored points, the structure S a
V-Flow generates on) and
the T-VAE posterior mean per vertex, written by `lato2.data.write_latents` (sharded Zarr v3,
atomic, train-only per-channel stats in ``stats.json``). Both are means, never samples, so the
same models and store give the same bytes.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from lato2.config import Params
from lato2.data.latents_write import write_latents
from lato2.data.store import SampleStore, open_store
from lato2.nn.io import load_checked
from lato2.tvae import encode as tvae_encode
from lato2.tvae.model import TVAE
from lato2.utils.atomic import write_json
from lato2.utils.progress import progress
from lato2.utils.threads import torch_threads
from lato2.vvae import encode as vvae_encode
from lato2.vvae.model import VVAE

SUMMARY_FILE = "summary.json"
log = logging.getLogger(__name__)


def _items(store: SampleStore, vvae: VVAE, tvae: TVAE, params: Params) -> Iterator[dict[str, Any]]:
    idx = list(range(len(store)))
    cfg = params.latents
    vlat = vvae_encode.posterior_means(vvae, store, idx, cfg.vvae_support, cfg.dilation)
    tlat = tvae_encode.posterior_means(tvae, store, idx)
    with progress(len(idx), desc="cache-latents", unit="mesh") as bar:
        for i, (coords, feats), tfeats in zip(idx, vlat, tlat, strict=True):
            yield {
                "id": store.ids[i],
                "split": store.split(i),
                "coords": coords,
                "feats": feats,
                "tfeats": tfeats,
            }
            bar.update(1)


def cache_latents(
    store_path: str | Path,
    vvae_dir: str | Path,
    tvae_dir: str | Path,
    out: str | Path,
    params: Params,
) -> dict[str, Any]:
    """Write the latent cache ``out`` (replacing any previous one); returns its summary,
    also written to ``out/summary.json``."""
    store = open_store(store_path)
    vvae, tvae = load_checked(vvae_dir, VVAE), load_checked(tvae_dir, TVAE)
    attrs = {
        "store": str(store_path),
        "vvae": str(vvae_dir),
        "tvae": str(tvae_dir),
        "vvae_support": params.latents.vvae_support,
        "dilation": params.latents.dilation,
    }
    with torch_threads(params.latents.num_threads):
        summary = write_latents(
            out,
            _items(store, vvae, tvae, params),
            params.latents.meshes_per_shard,
            extra_attrs=attrs,
        )
    write_json(Path(out) / SUMMARY_FILE, summary)
    return summary
