from __future__ import annotations

from pydantic import Field

from lato2.config.base import Section


class IngestConfig(Section):
    """Cleanup steps (each can be switched off) and acceptance filters for real meshes."""

    extensions: tuple[str, ...] = (".obj", ".ply", ".off", ".stl", ".glb", ".gltf")
    merge_close_vertices: bool = True
    merge_threshold: float = Field(1e-6, gt=0, lt=0.1, description="fraction of the bbox diagonal")
    remove_duplicates: bool = True
    remove_degenerate: bool = True
    remove_unreferenced: bool = True
    repair_non_manifold: bool = True
    drop_small_components: bool = False
    min_component_fraction: float = Field(0.01, ge=0, lt=1, description="of the bbox diagonal")
    min_vertices: int = Field(4, ge=3)
    max_vertices: int = Field(20000, ge=3)
    max_file_mb: float = Field(256.0, gt=0)
    max_reject_fraction: float = Field(0.5, ge=0, le=1)
    workers: int = Field(2, ge=1)
