"""VDF sampling, vertex clustering, the Zarr sample store and its torch Dataset, and the
latent cache the flows train on.

The names below load on first use (PEP 562), so that importing a light submodule such as
``lato2.data.latent_stats`` does not pull in zarr: `lato2 connect` and `lato2 generate`
start faster that way.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "LatentStore": "lato2.data.latents",
    "LatentStoreError": "lato2.data.latents",
    "open_latents": "lato2.data.latents",
    "write_latents": "lato2.data.latents",
    "SampleStore": "lato2.data.store",
    "open_store": "lato2.data.store",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'lato2.data' has no attribute {name!r}")
