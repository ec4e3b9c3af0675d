"""Topology-adaptive editing (issue 14): mesh stitching and part transformation.

Both keep the connectivity that is known and let the T-Flow regenerate only where parts
meet: the union of vertices goes through the flow with the latents of the kept vertices
held (`lato2.tflow.sample.sample_topology`'s ``hold``), and only the junction region's faces
come from the decoded edges (`region.py` gives the rules, `merge.py` the faces).
"""
