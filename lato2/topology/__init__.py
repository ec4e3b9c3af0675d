"""Face recovery: an edge set -> consistently wound polygon faces (``recover_faces``); and
the surface repair after it that generation and editing share (``repair``, ``fans``,
``flips``, with ``close``, ``fill`` and ``intersect``).

This package imports no model code; the T-VAE's pair decoding lives in `lato2.tvae`.
"""

from lato2.topology.faces import recover_faces, write_recovered

__all__ = ["recover_faces", "write_recovered"]
