"""Vertex selections of `lato2 transform-part`: ``box:``, ``sphere:`` and ``ids:FILE``.

A selection is parsed before any model loads, so a typo costs nothing and writes nothing;
every error is a `SelectionError` with a one-line reason.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

KINDS = ("box", "sphere", "ids")


class SelectionError(ValueError):
    """A selection or transform argument that cannot be used (one line)."""


def _floats(text: str, count: int, what: str) -> np.ndarray:
    parts = text.split(",")
    if len(parts) != count:
        raise SelectionError(f"{what}: expected {count} comma-separated numbers, got {text!r}")
    try:
        vals = np.array([float(p) for p in parts])
    except ValueError:
        raise SelectionError(f"{what}: not a number in {text!r}") from None
    if not np.isfinite(vals).all():
        raise SelectionError(f"{what}: non-finite value in {text!r}")
    return vals


def _ids(path: Path, n: int) -> np.ndarray:
    if not path.is_file():
        raise SelectionError(f"ids: no such file {path}")
    ids = []
    for lineno, raw in enumerate(path.read_text(errors="replace").splitlines(), 1):
        tok = raw.split("#", 1)[0].strip()
        if not tok:
            continue
        if not tok.lstrip("-").isdigit():
            raise SelectionError(f"ids: {path}: line {lineno}: not a vertex index: {tok!r}")
        ids.append(int(tok))
    idx = np.asarray(ids, np.int64)
    if idx.size and (idx.min() < 0 or idx.max() >= n):
        raise SelectionError(f"ids: {path}: index out of range 0..{n - 1}")
    mask = np.zeros(n, bool)
    mask[idx] = True
    return mask


def select_vertices(spec: str, vertices: np.ndarray) -> np.ndarray:
    """``[V]`` bool mask of the vertices that ``spec`` selects, in the mesh's own coordinates.

    Empty and all-vertex selections are errors: neither leaves two parts to join."""
    kind, sep, arg = spec.partition(":")
    if not sep or kind not in KINDS:
        raise SelectionError(f"selection {spec!r}: use box:..., sphere:... or ids:FILE")
    v = np.asarray(vertices, np.float64)
    if kind == "box":
        b = _floats(arg, 6, "box")
        lo, hi = b[:3], b[3:]
        if (lo > hi).any():
            raise SelectionError(f"box: min above max in {arg!r}")
        mask = ((v >= lo) & (v <= hi)).all(axis=1)
    elif kind == "sphere":
        s = _floats(arg, 4, "sphere")
        if s[3] <= 0:
            raise SelectionError(f"sphere: radius must be > 0, got {s[3]}")
        mask = np.linalg.norm(v - s[:3], axis=1) <= s[3]
    else:
        mask = _ids(Path(arg), len(v))
    return require_split(mask, spec)


def require_split(mask: np.ndarray, spec: str) -> np.ndarray:
    """``mask``, or a `SelectionError` when it is empty or whole: neither leaves two parts
    to join."""
    if not mask.any():
        raise SelectionError(f"selection {spec!r} selects no vertex")
    if mask.all():
        raise SelectionError(f"selection {spec!r} selects every vertex: nothing stays fixed")
    return mask


def parse_rotation(text: str) -> tuple[int, float]:
    """``AXIS,DEG`` (AXIS x, y or z) as ``(axis index, degrees)``."""
    axis, sep, deg = text.partition(",")
    if not sep or axis.strip().lower() not in ("x", "y", "z"):
        raise SelectionError(f"--rotate {text!r}: use AXIS,DEG with AXIS x, y or z")
    return "xyz".index(axis.strip().lower()), float(_floats(deg, 1, "--rotate")[0])


def parse_translation(text: str) -> np.ndarray:
    """``X,Y,Z`` as a ``[3]`` offset."""
    return _floats(text, 3, "--translate")
