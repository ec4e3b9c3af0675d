"""The T-VAE family: vertices (+ edges through the attention mask) -> per-vertex latent -> edges.

``model`` (the network), ``loss``, ``edge_head`` (symmetric pairwise head), ``offset_sketch``
(the neighbour-offset latent code and its matched-filter readout), ``batch`` (padded batches
and training candidates, with ``candidates`` and ``knn``), ``pairs`` (edge decoding: kNN
candidates or chunked all-pairs), ``calibrate`` (edge threshold), ``evaluate``, ``plot`` and
``stage`` (the `train-tvae` / `eval-tvae` logic). This file imports nothing.
"""
