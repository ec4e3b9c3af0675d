"""Deterministic train/val/test assignment from a hash of the mesh id.

The split depends on the id (and ``split.salt``) only, not on the seed, the input order or the
other meshes: adding meshes never moves an existing one to another split, and runs with
different seeds are evaluated on the same held-out meshes.
"""

from __future__ import annotations

from lato2.config.split import SplitConfig
from lato2.utils.seeding import stable_hash

SPLITS: tuple[str, ...] = ("train", "val", "test")


def split_of(mesh_id: str, cfg: SplitConfig) -> str:
    """'test' for a hash below test_fraction, then 'val' up to test + val, else 'train'."""
    u = stable_hash("split", cfg.salt, mesh_id) / 2.0**64
    if u < cfg.test_fraction:
        return "test"
    if u < cfg.test_fraction + cfg.val_fraction:
        return "val"
    return "train"
