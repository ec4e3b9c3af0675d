"""Editing (`lato2 stitch`, `lato2 transform-part`): the junction rule and the hole closing."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from lato2.config.base import Section


class EditConfig(Section):
    # stitching junction: vertices within radius_scale x the median edge of another input,
    # grown by `rings` edge rings inside their own input (lato2.edit.region)
    radius_scale: float = Field(2.0, gt=0)
    rings: int = Field(1, ge=0)
    # the rims (open boundary loops) of two inputs that come within rim_gap x the smaller
    # rim's diameter of each other join the junction too (lato2.edit.region.facing_rims;
    # 0 = off)
    rim_gap: float = Field(0.25, ge=0)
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
    # after the T-Flow's faces: fill the boundary loops that touch the regenerated vertices
    # (stitching: loops of two inputs are bridged first), minimum-area triangles
    # (lato2.topology.close); loops longer than max_hole_edges stay open
    close_holes: bool = True
    max_hole_edges: int = Field(256, ge=3)
    # a fill is kept per "loop" (all of its triangles or none) or per "triangle" (every one
    # that cuts nothing; lato2.edit.merge.clean_fills)
    fill_unit: Literal["loop", "triangle"] = "triangle"
    # before the closing, drop the regenerated faces that cut another face (the input faces
    # are never dropped); their hole is then closed like any other (lato2.edit.merge.repair)
    drop_self_intersecting: bool = True
    # after the closing, rounds of: drop the regenerated faces that block an open hole's
    # fill, close again (lato2.edit.merge.repair; 0 = off)
    regrow_rounds: int = Field(3, ge=0, le=16)
    # last, close each hole still open with a fan from a new vertex at its centroid, when
    # the fan cuts nothing (lato2.edit.merge.centre_fans: the holes whose every
    # triangulation needs an existing edge)
    centre_fill: bool = True
    # each closing ends with a plain fill (no preference across parts, no quads) of the
    # loops still open (lato2.edit.merge.repair)
    refill_plain: bool = True
    # join a loop of one input to the nearest loop of another before filling (a band across
    # a seam that the T-Flow left wholly open); off: it also joins small holes on either side,
    # whose band cuts the surface (docs/experiments.md, "Editing with the new closing")
    bridge: bool = False
    # drop the regenerated faces that no path of faces joins to an input face (floating
    # patches at a seam; lato2.edit.merge.attached)
    drop_islands: bool = True
