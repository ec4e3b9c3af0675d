"""Atomic writes: a crashed or killed stage never leaves a half-written artifact behind."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary sibling path; rename it onto ``path`` only if the block succeeds.

    Works for files and directories alike (an existing directory is replaced).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent)) / path.name
    try:
        yield tmp
        if path.is_dir() and not path.is_symlink():
            old = _backup_name(path)
            os.replace(path, old)
            os.replace(tmp, path)  # a kill between the two renames is undone by recover()
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    finally:
        shutil.rmtree(tmp.parent, ignore_errors=True)


def _backup_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.old.{os.getpid()}")


def recover(path: str | Path) -> Path:
    """Undo a replacement of directory ``path`` that was killed between its two renames.

    Readers of directories written by ``atomic_path`` call this first: if ``path`` is gone
    but its previous version still stands aside, that version is put back.
    """
    path = Path(path)
    if not path.exists():
        olds = sorted(path.parent.glob(f".{path.name}.old.*"), key=lambda p: p.stat().st_mtime)
        if olds:
            os.replace(olds[-1], path)
    return path


def write_bytes(path: str | Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text(path: str | Path, text: str) -> None:
    write_bytes(path, text.encode("utf-8"))


def write_json(path: str | Path, obj: object) -> None:
    """Deterministic JSON (sorted keys, fixed indent) so DVC hashes are stable."""
    write_text(path, json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n")
