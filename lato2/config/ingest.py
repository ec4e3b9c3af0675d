from __future__ import annotations

from pydantic import Field, field_validator, model_validator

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
    mesh_timeout_s: float = Field(600.0, gt=0, description="per mesh; a hung worker is killed")

    @field_validator("extensions")
    @classmethod
    def _dotted_lower(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        bad = [e for e in v if not e.startswith(".") or len(e) < 2]
        if bad:
            raise ValueError(f"extensions must look like '.obj' (got {bad})")
        return tuple(e.lower() for e in v)

    @model_validator(mode="after")
    def _vertex_range(self) -> IngestConfig:
        if self.min_vertices > self.max_vertices:
            raise ValueError("ingest.min_vertices must be <= ingest.max_vertices")
        return self
