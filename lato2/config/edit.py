"""Editing (`lato2 stitch`, `lato2 transform-part`): the junction rule and the hole closing."""

from __future__ import annotations

from pydantic import Field

from lato2.config.base import Section


class EditConfig(Section):
    # stitching junction: vertices within radius_scale x the median edge of another input,
    # grown by `rings` edge rings inside their own input (lato2.edit.region)
    radius_scale: float = Field(2.0, gt=0)
    rings: int = Field(1, ge=0)
    # after the T-Flow's faces: fill the boundary loops that touch the regenerated vertices
    # (stitching: loops of two inputs are bridged first), minimum-area triangles
    # (lato2.topology.close); loops longer than max_hole_edges stay open
    close_holes: bool = True
    max_hole_edges: int = Field(256, ge=3)
