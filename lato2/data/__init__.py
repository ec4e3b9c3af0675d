"""VDF sampling, vertex clustering, the Zarr sample store and its torch Dataset."""

from lato2.data.store import SampleStore, open_store

__all__ = ["SampleStore", "open_store"]
