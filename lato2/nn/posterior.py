"""The posterior's initial log-variance, shared by both VAEs.

With the usual 0 (the release zero-initialises the latent projection) the sampled latent
starts as unit noise around a near-zero mean: the decoder sees no signal for hundreds of
steps, learns to ignore z, and a small KL weight never pulls it back. Both VAEs therefore
start near-deterministic (posterior std e^-3) and let the KL widen it.
"""

from __future__ import annotations

INIT_LOGVAR = -6.0
