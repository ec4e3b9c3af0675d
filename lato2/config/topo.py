from __future__ import annotations

from pydantic import Field

from lato2.config.base import Section


class TopoConfig(Section):
    """Topology: edges -> polygon faces (``lato2.topology.recover_faces``)."""

    max_face_sides: int = Field(4, ge=3, le=64, description="largest polygon recovered")
    min_wedge_fraction: float = Field(
        0.5, ge=0.0, le=1.0, description="a face needs this share of corners to be wedges"
    )
    weak_edge_prob: float = Field(
        0.5, ge=0.0, le=1.0, description="edges below this probability are no chords/rotation"
    )
    refine_passes: int = Field(
        1, ge=0, le=8, description="re-rank with vertex normals taken from the faces found"
    )
    max_ngon_nonplanarity: float = Field(
        0.25, ge=0.0, description="n-gon corners' RMS distance to their plane / RMS edge length"
    )
    triangle_mesh_quad_share: float = Field(
        0.05,
        ge=0.0,
        le=1.0,
        description="below this share of quads the mesh is a triangle mesh: outlines stay holes",
    )
    min_orbit_sides: int = Field(
        3, ge=3, le=64, description="shortest gap orbit (after tri/quad selection) made a face"
    )
    gap_passes: int = Field(
        6, ge=0, le=64, description="face-tracing passes in the gaps the tri/quad faces left"
    )
