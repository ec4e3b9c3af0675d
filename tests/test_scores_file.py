"""The split of a stage's scores into every score (scores.json) and the DVC headline."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lato2.utils.scores_file import headline, write_scores

SCORES = {"edge_f1": 0.7, "references": {"knn4": {"edge_f1": 0.6}}, "num_meshes": 3}
KEYS = {"edge_f1": "edge_f1", "knn4_edge_f1": "references.knn4.edge_f1"}


def test_headline_reads_dotted_paths_into_flat_names() -> None:
    assert headline(SCORES, KEYS) == {"edge_f1": 0.7, "knn4_edge_f1": 0.6}


def test_a_missing_score_or_a_table_is_an_error_not_a_dropped_column() -> None:
    with pytest.raises(KeyError, match="references.bpa.edge_f1"):
        headline(SCORES, {"bpa": "references.bpa.edge_f1"})
    with pytest.raises(ValueError, match="is a table"):
        headline(SCORES, {"knn4": "references.knn4"})


def test_write_scores_writes_both_files_and_nothing_when_the_headline_is_wrong(
    tmp_path: Path,
) -> None:
    write_scores(tmp_path / "a", SCORES, KEYS)
    assert json.loads((tmp_path / "a" / "scores.json").read_text()) == SCORES
    assert json.loads((tmp_path / "a" / "metrics.json").read_text()) == headline(SCORES, KEYS)
    write_scores(tmp_path / "b", SCORES, KEYS, scores_file="tables.json")
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == ["metrics.json", "tables.json"]
    with pytest.raises(KeyError):
        write_scores(tmp_path / "c", SCORES, {"x": "nope"})
    assert not (tmp_path / "c").exists()
