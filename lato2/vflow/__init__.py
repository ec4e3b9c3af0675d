"""The V-Flow family: a rectified flow over the V-VAE's sparse latent, on the structure S of
a condition point cloud, conditioned on the cloud (cross-attention) and the vertex count.

``structure`` (S from a point cloud, behind the `StructureFn` interface; the latent cache
encodes the V-VAE on the same S), ``condition`` (the point-cloud condition encoders), ``model`` (the velocity network `VFlow`), ``data``, ``loss``, ``sample``,
``evaluate`` and ``stage`` (`train-vflow`). This file imports nothing.
"""
