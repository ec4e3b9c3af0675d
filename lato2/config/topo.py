from __future__ import annotations

from pydantic import Field

from lato2.config.base import Section


class TopoConfig(Section):
    """Topology: edges -> polygon faces (``lato2.topology.recover_faces``)."""

    max_face_sides: int = Field(
        32, ge=3, le=64, description="largest polygon recovered (4: triangles and quads only)"
    )
    weak_edge_prob: float = Field(
        0.5, ge=0.0, le=1.0, description="edges below this probability are no chords/rotation"
    )
