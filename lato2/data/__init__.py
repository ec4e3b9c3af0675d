"""VDF sampling, vertex clustering, the Zarr sample store and its torch Dataset, and the
latent cache the flows train on."""

from lato2.data.latents import LatentStore, LatentStoreError, open_latents, write_latents
from lato2.data.store import SampleStore, open_store

__all__ = [
    "LatentStore",
    "LatentStoreError",
    "SampleStore",
    "open_latents",
    "open_store",
    "write_latents",
]
