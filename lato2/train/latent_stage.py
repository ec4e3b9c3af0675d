"""The opening both flows' training stages share: they train on a latent cache beside its
sample store, against the VAE that made the latents, checked to match the flow's config
before any work, all under the flow's torch thread count."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, TypeVar

from torch import nn

from lato2.config import Params
from lato2.data.latents import LatentStore, open_latents
from lato2.data.store import SampleStore, open_store
from lato2.nn.io import load_checked
from lato2.utils.threads import torch_threads

V = TypeVar("V", bound=nn.Module)


@dataclass(frozen=True)
class LatentStage(Generic[V]):
    """A flow's training stage, called as ``stage(latents_path, store_path, vae_dir, out,
    params)``: open the store, the cache and the ``vae_cls`` model, ``check`` them against
    ``params``, then ``train(store, latents, vae, out, params)`` (the val metrics), all on
    ``num_threads(params)`` torch threads."""

    vae_cls: type[V]
    num_threads: Callable[[Params], int]
    check: Callable[[Params, SampleStore, V], None]
    train: Callable[[SampleStore, LatentStore, V, Path, Params], dict[str, Any]]

    def __call__(
        self,
        latents_path: str | Path,
        store_path: str | Path,
        vae_dir: str | Path,
        out: str | Path,
        params: Params,
    ) -> dict[str, Any]:
        with torch_threads(self.num_threads(params)):
            store, latents = open_store(store_path), open_latents(latents_path)
            vae = load_checked(vae_dir, self.vae_cls)
            self.check(params, store, vae)
            return self.train(store, latents, vae, Path(out), params)


def require_same(pairs: dict[str, tuple[object, object]]) -> None:
    """One ValueError naming each ``what: (the flow's value, the other's)`` that differs, so
    a flow never trains against a VAE or a store it does not fit."""
    bad = [f"{what}: {a} != {b}" for what, (a, b) in pairs.items() if a != b]
    if bad:
        raise ValueError("; ".join(bad))


def store_latent_res(store: SampleStore) -> object:
    """The latent grid the store was sampled at (None for a store that does not say)."""
    return store.params.get("grid", {}).get("latent_res")
