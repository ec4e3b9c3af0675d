"""Procedural synthetic meshes (LATO.2 trains on 100K of them next to real assets).

primitives -> subdivide -> deform -> compose, drawn by ``recipe``, checked by ``checks``,
written by ``generate.synth_folder`` in the same layout as ``ingest``.
"""
