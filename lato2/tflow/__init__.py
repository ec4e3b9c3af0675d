"""The T-Flow family: a rectified flow over per-vertex topology latents, conditioned on the
realized vertices (token positions) and a coarse geometric context c_g.

``model`` (the velocity network `TFlow`), ``context`` (c_g: a 3D CNN over the coarse
occupancy, turned into position-coded tokens) and ``occupancy`` (the dense occupancy grid the
network reads, and the fallback S built from the vertex set). This file imports nothing.
"""
