"""Per-item RNG streams: a mesh's random draws depend on (seed, its id) only, never on worker
count, shard count or processing order, so DVC caches are shareable across machines."""

from __future__ import annotations

import hashlib

import numpy as np


def stable_hash(*keys: object) -> int:
    h = hashlib.sha256("\x1f".join(str(k) for k in keys).encode("utf-8")).digest()
    return int.from_bytes(h[:8], "little")


def rng_for(seed: int, *keys: object) -> np.random.Generator:
    return np.random.default_rng(stable_hash(seed, *keys))
