"""The base of every score record, so each one serialises to JSON the same way."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict

import numpy as np


class Scores:
    """Mixin for frozen score dataclasses: ``as_dict`` gives the fields for a metrics JSON."""

    def as_dict(self) -> dict[str, float | int]:
        return asdict(self)  # every subclass is a dataclass


def mean_scores(
    per_mesh: Sequence[Mapping[str, float]], keys: Sequence[str]
) -> dict[str, float | int]:
    """Mean of each of ``keys`` over per-mesh score dicts, plus ``num_meshes``. An empty set
    is an error: a metrics file with no meshes behind it would read as a result."""
    if not per_mesh:
        raise ValueError("no meshes to evaluate")
    means: dict[str, float | int] = {k: float(np.mean([s[k] for s in per_mesh])) for k in keys}
    return {**means, "num_meshes": len(per_mesh)}
