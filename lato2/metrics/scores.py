"""The base of every score record, so each one serialises to JSON the same way."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict

import numpy as np

from lato2.config.data import SYNTHETIC_ID_PREFIX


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


def by_source(
    ids: Sequence[str],
    mean_of: Callable[[list[int]], Mapping[str, float | int]],
    keys: Sequence[str],
) -> dict[str, float | int]:
    """``synth_<key>`` and ``real_<key>`` (and ``*_num_meshes``): ``mean_of`` the positions
    of the synthetic meshes among ``ids``, then of the real ones. Synthetic meshes are the
    controlled check that a model learns a distribution it has seen, real ones the product,
    and a mean over both hides which one moved. A group with no mesh has only its count."""
    out: dict[str, float | int] = {}
    for name, synthetic in (("synth", True), ("real", False)):
        group = [j for j, i in enumerate(ids) if i.startswith(SYNTHETIC_ID_PREFIX) == synthetic]
        out[f"{name}_num_meshes"] = len(group)
        if group:
            means = mean_of(group)
            out.update({f"{name}_{k}": means[k] for k in keys})
    return out
