"""Editing (`lato2 stitch`, `lato2 transform-part`): the junction rule and the hole closing."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from lato2.config.base import Section
from lato2.config.close import CloseConfig


class EditConfig(Section):
    # stitching junction: vertices within radius_scale x the median edge of another input,
    # grown by `rings` edge rings inside their own input (lato2.edit.region)
    radius_scale: float = Field(2.0, gt=0)
    rings: int = Field(1, ge=0)
    # the rims (open boundary loops) of two inputs that come within rim_gap x the smaller
    # rim's diameter of each other join the junction too (lato2.edit.region.facing_rims;
    # 0 = off)
    rim_gap: float = Field(0.25, ge=0)
    # inputs stitched where they are (--align none, or auto when they touch or their rims
    # face each other) keep every input face, and only faces that bridge two inputs are
    # added (as --keep-internal), and the closing bridges two inputs' loops (close.bridge on):
    # far faces stay exactly as they were, the halves in one piece (lato2.edit.stitch)
    in_place_keep: bool = True
    # stitching drops the input polygons that repeat another's corners (double-sided
    # sheets), whose rims would otherwise not read as open (PolyMesh.without_repeated_faces)
    drop_repeated_faces: bool = True
    # stitching keeps the fewest junction faces that hold each piece of an input together
    # (lato2.edit.region.hold_together): "retry" only when the plain stitch leaves more than
    # one component at the junction, keeping the better of the two (lato2.edit.stitch)
    hold_together: Literal["off", "retry", "always"] = "retry"
    # stitching, last: put back the dropped input faces that still fit (no edge in a third
    # face, cutting nothing): "join" only those that reconnect a piece of an input, "fits"
    # every one (lato2.edit.merge.reattach)
    reattach: Literal["off", "join", "fits"] = "join"
    # after the T-Flow's faces: the hole closing around the regenerated vertices
    # (lato2.config.close, the rules generation shares; stitching: the inputs are the parts,
    # transforming: the moved and unmoved vertices)
    close: CloseConfig = CloseConfig()
    # drop the regenerated faces that no path of faces joins to an input face (floating
    # patches at a seam; lato2.edit.merge.attached)
    drop_islands: bool = True
