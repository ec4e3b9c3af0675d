"""The hole closing of a surface (`lato2.topology.repair`): one model, two users.

Generation (`generate.close`, after the T-Flow's faces) and editing (`edit.close`, after the
regenerated junction) run the same closing, so its rules are one type. Each user has its own
copy of the values rather than one shared section: the DVC stages that generate read the
`generate` section only, so `dvc exp run -S generate.close.regrow_rounds=0` ablates
generation and nothing else, an editing knob reruns no stage, and the paper profile can turn
generation's closing off (`generate.close.close_holes: false`) while editing keeps its own.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from lato2.config.base import Section


class CloseConfig(Section):
    # fill the boundary loops that touch the region (generation: every vertex; editing: the
    # regenerated ones) with minimum-area triangles (lato2.topology.close); loops longer
    # than max_hole_edges stay open (an outer boundary, not a hole)
    close_holes: bool = True
    max_hole_edges: int = Field(256, ge=3)
    # a fill is kept per "loop" (all of its triangles or none) or per "triangle" (every one
    # that cuts nothing; lato2.topology.fill.clean_fills)
    fill_unit: Literal["loop", "triangle"] = "triangle"
    # before the closing, drop the new faces (generation: every face; editing: the
    # regenerated ones, never the input's) that cut another face; their hole is then closed
    # like any other (lato2.topology.repair)
    drop_self_intersecting: bool = True
    # after the closing, rounds of: drop the new and fill faces that block an open hole's
    # fill, close again (lato2.topology.repair; 0 = off)
    regrow_rounds: int = Field(3, ge=0, le=16)
    # last, close each hole still open with a fan from a new vertex at its centroid, when
    # the fan cuts nothing (lato2.topology.fans: the holes whose every triangulation needs
    # an existing edge; adds a vertex per closed hole)
    centre_fill: bool = True
    # a loop with at least this share of its vertices on the condition's own boundary
    # (estimated from its points: lato2.topology.point_boundary) is an open sheet's rim, not
    # a hole, and stays open (no fill, no regrow, no centre fan), so an open surface does
    # not come out as a closed shell; only generation knows a condition (editing passes no
    # boundary, so there it does nothing); 0 = off (every loop is a hole)
    open_rim_share: float = Field(0.5, ge=0.0, le=1.0)
    # The two rules below need parts (a label per vertex: editing's inputs, or moved and
    # unmoved vertices); generation closes one surface without parts, where they do nothing.
    # Each closing ends with a plain fill (no preference across parts, no quads) of the
    # loops still open (lato2.topology.repair). Generation's default is false (it never
    # passed it), editing's true.
    refill_plain: bool = True
    # join a loop of one part to the nearest loop of another before filling (a band across
    # a seam that the T-Flow left wholly open); off: it also joins small holes on either side,
    # whose band cuts the surface (docs/experiments.md, "Editing with the new closing")
    bridge: bool = False
