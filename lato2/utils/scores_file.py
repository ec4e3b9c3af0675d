"""A stage's scores as two files: every score in ``scores.json``, the headline in ``metrics.json``.

`dvc metrics show` and `dvc exp show` print one table with the union of every metrics file's
keys, so a stage that declared all its scores (references, synthetic and real splits, per-row
tables) made that table a hundred columns wide. Each stage therefore declares only its
``metrics.json`` as DVC metrics: a few flat keys chosen by the stage (`HeadlineKeys`), each
a dotted path into the full scores. ``scores.json`` is a plain output beside it, and it is
what scripts and later stages read.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from lato2.utils.atomic import write_json

METRICS_FILE = "metrics.json"
SCORES_FILE = "scores.json"

HeadlineKeys = Mapping[str, str]
"""Headline name -> dotted path of the score in the full scores (e.g. ``references.fps.cd_l1``)."""


def headline(scores: Mapping[str, Any], keys: HeadlineKeys) -> dict[str, Any]:
    """The flat ``{name: scores[path]}`` of ``keys``; a path the scores lack is an error (a
    renamed score must not drop silently out of the metrics table)."""
    out: dict[str, Any] = {}
    for name, path in keys.items():
        value: Any = scores
        for part in path.split("."):
            if not isinstance(value, Mapping) or part not in value:
                raise KeyError(f"headline {name!r}: no score at {path!r}")
            value = value[part]
        if isinstance(value, Mapping):
            raise ValueError(f"headline {name!r}: {path!r} is a table, not a score")
        out[name] = value
    return out


def write_scores(
    out: str | Path,
    scores: Mapping[str, Any],
    keys: HeadlineKeys,
    scores_file: str = SCORES_FILE,
) -> None:
    """``out/scores_file`` (every score) and ``out/metrics.json`` (the headline of ``keys``),
    each written atomically."""
    out, top = Path(out), headline(scores, keys)  # a missing headline fails before any write
    write_json(out / scores_file, dict(scores))
    write_json(out / METRICS_FILE, top)
