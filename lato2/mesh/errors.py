"""The one error for a mesh that parses but has no usable geometry.

Normalisation (zero-extent bounding box) and VDF sampling (zero surface area) both raise it,
so a stage can turn either into a rejection row with a single ``except``.
"""

from __future__ import annotations


class DegenerateMeshError(ValueError):
    """A mesh with no usable extent or surface: it cannot be normalised or sampled."""
