"""The V-VAE family: points + VDF -> sparse latent -> vertices.

``model`` (the network), ``blocks`` (its encoder/decoder parts), ``targets`` (per-level
occupancy and offset targets), ``loss``, ``batch`` (store items -> model inputs), ``calibrate``
(per-level prune thresholds), ``evaluate``, ``plot`` and ``stage`` (the `train-vvae` /
`eval-vvae` logic). Import the module you need; this file imports nothing, so that a family
above this one (the V-Flow) can load the model without the stage's dependencies.
"""
