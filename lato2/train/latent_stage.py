"""The opening both flows' training stages share: they train on a latent cache beside its
sample store, against the VAE that made the latents, checked to match the flow's config
before any work, all under the flow's torch thread count."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from torch import nn

from lato2.config import Params
from lato2.data.latents import LatentStore, open_latents
from lato2.data.store import SampleStore, open_store
from lato2.nn.io import load_checked
from lato2.utils.threads import torch_threads

V = TypeVar("V", bound=nn.Module)


def train_on_latents(
    latents_path: str | Path,
    store_path: str | Path,
    vae_dir: str | Path,
    out: str | Path,
    params: Params,
    vae_cls: type[V],
    num_threads: int,
    check: Callable[[Params, SampleStore, V], None],
    train: Callable[[SampleStore, LatentStore, V, Path, Params], dict[str, Any]],
) -> dict[str, Any]:
    """Open the store, the cache and the ``vae_cls`` model, ``check`` them against
    ``params``, then ``train(store, latents, vae, out, params)`` (the val metrics)."""
    with torch_threads(num_threads):
        store, latents = open_store(store_path), open_latents(latents_path)
        vae = load_checked(vae_dir, vae_cls)
        check(params, store, vae)
        return train(store, latents, vae, Path(out), params)
