"""The latent cache (`lato2 cache-latents`): both VAEs' posterior means, for the flows."""

from __future__ import annotations

from pydantic import Field

from lato2.config.base import Section


class LatentsConfig(Section):
    meshes_per_shard: int = Field(64, ge=1)  # meshes per Zarr shard group
    num_threads: int = Field(1, ge=1)  # torch threads while encoding
