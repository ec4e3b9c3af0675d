"""Atomic writes: a killed write never leaves a half-written artifact, nor loses the old one."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from lato2.utils.atomic import atomic_path, recover, write_json, write_text


def test_failed_write_keeps_previous_file(tmp_path: Path) -> None:
    f = tmp_path / "a.txt"
    write_text(f, "old")
    with pytest.raises(RuntimeError), atomic_path(f) as tmp:
        tmp.write_text("half")
        raise RuntimeError("killed")
    assert f.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]  # no temp litter


def test_directory_replaced_whole(tmp_path: Path) -> None:
    d = tmp_path / "ckpt"
    for text in ("one", "two"):
        with atomic_path(d) as tmp:
            tmp.mkdir()
            (tmp / "w").write_text(text)
    assert (d / "w").read_text() == "two"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ckpt"]


def test_recover_restores_directory_after_kill_between_renames(tmp_path: Path) -> None:
    d = tmp_path / "last"
    d.mkdir()
    (d / "w").write_text("previous")
    os.replace(d, tmp_path / ".last.old.1234")  # the state a kill after the first rename leaves
    assert recover(d) == d
    assert (d / "w").read_text() == "previous"
    assert recover(d) == d  # idempotent when nothing is missing


def test_json_is_deterministic_and_rejects_nan(tmp_path: Path) -> None:
    write_json(tmp_path / "m.json", {"b": 1, "a": 2})
    assert (tmp_path / "m.json").read_text() == '{\n  "a": 2,\n  "b": 1\n}\n'
    with pytest.raises(ValueError):
        write_json(tmp_path / "n.json", {"x": float("nan")})
