from __future__ import annotations

from pydantic import Field

from lato2.config.base import Section


class TopoConfig(Section):
    """Topology: edges -> polygon faces (``lato2.topology.recover_faces``)."""

    max_face_sides: int = Field(
        32, ge=3, le=64, description="largest polygon recovered (4: triangles and quads only)"
    )
    min_wedge_fraction: float = Field(
        0.5, ge=0.0, le=1.0, description="a face needs this share of corners to be wedges"
    )
    sure_wedge_fraction: float = Field(
        0.6,
        ge=0.0,
        le=1.0,
        description="cycles below this wedge share are tried only after the gap faces",
    )
    weak_edge_prob: float = Field(
        0.5, ge=0.0, le=1.0, description="edges below this probability are no chords/rotation"
    )
    refine_passes: int = Field(
        1, ge=0, le=8, description="re-rank with vertex normals taken from the faces found"
    )
    max_ngon_nonplanarity: float = Field(
        0.25, ge=0.0, description="gap faces' RMS distance to their plane / RMS edge length"
    )
    min_gap_sides: int = Field(
        3, ge=3, le=64, description="shortest gap orbit (after the tri/quad selection) kept"
    )
    gap_passes: int = Field(
        6, ge=0, le=64, description="gap-tracing passes (sure orbits first, then the rest)"
    )
    gap_fold_cos: float = Field(
        -0.5,
        ge=-1.0,
        le=1.0,
        description="a gap orbit whose normal meets its neighbours' below this cosine is a rim",
    )
    triangle_mesh_quad_share: float = Field(
        0.05,
        ge=0.0,
        le=1.0,
        description="below this share of quads the mesh is a triangle mesh: outlines stay holes",
    )
