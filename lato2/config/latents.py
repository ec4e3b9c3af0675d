"""The latent cache (`lato2 cache-latents`): both VAEs' posterior means, for the flows."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from lato2.config.base import Section


class LatentsConfig(Section):
    meshes_per_shard: int = Field(64, ge=1)  # meshes per Zarr shard group
    num_threads: int = Field(1, ge=1)  # torch threads while encoding
    # V-VAE latent cells: "points" = the cells of the stored surface points (dilated), the
    # structure S a V-Flow is given at generation; "store" = coarse_coords, which also hold
    # cells reached only by a ground-truth vertex (lato2/vflow/structure.py)
    vvae_support: Literal["points", "store"] = "points"
    dilation: int = Field(0, ge=0, le=4)  # cells added around each point cell ("points")
