"""Metrics: mesh-vs-mesh surface scores, fine-grid vertex-set scores, and set scores for
edges and polygon faces (with the canonical polygon form ``lato2.topology`` shares)."""

from lato2.metrics.distance import NearestPairs
from lato2.metrics.sampling import normalize_unit_box, sample_surface
from lato2.metrics.sets import (
    SetScores,
    canonical_edges,
    canonical_polygon,
    canonical_polygons,
    polygon_prf,
    set_prf,
)
from lato2.metrics.surface import SurfaceScores, surface_metrics
from lato2.metrics.vertex import VertexScores, vertex_metrics

__all__ = [
    "NearestPairs",
    "SetScores",
    "SurfaceScores",
    "VertexScores",
    "canonical_edges",
    "canonical_polygon",
    "canonical_polygons",
    "normalize_unit_box",
    "polygon_prf",
    "sample_surface",
    "set_prf",
    "surface_metrics",
    "vertex_metrics",
]
