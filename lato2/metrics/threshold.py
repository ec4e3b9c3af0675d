"""Pick a probability threshold by F1 on training items (never on val).

Shared by the T-VAE edge threshold and the V-VAE per-level prune thresholds: at the CPU
scale neither head is calibrated (the asymmetric focal loss pushes probabilities up), so a
fixed 0.5 is arbitrary.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

GRID = np.round(np.arange(0.05, 0.96, 0.025), 3)


def spread(items: Sequence[int], count: int) -> list[int]:
    """At most ``count`` items taken at an even stride (first included): the calibration
    meshes, drawn across the whole train split rather than its first few."""
    step = max(1, len(items) // max(count, 1))
    return [int(i) for i in items[::step][:count]]


def f1_curve(probs: np.ndarray, is_true: np.ndarray, num_true: int) -> np.ndarray:
    """F1 at every threshold of `GRID`, from candidate probabilities, whether each candidate
    is a true item, and ``num_true`` true items in all (some may never be candidates)."""
    kept = probs[:, None] >= GRID[None]
    tp = (kept & is_true[:, None]).sum(0)
    pred = kept.sum(0)
    return 2.0 * tp / np.maximum(pred + num_true, 1)


def best_threshold(curves: Sequence[np.ndarray]) -> float:
    """The `GRID` threshold with the highest mean F1 (the lowest one on ties)."""
    if not curves:
        raise ValueError("no items to calibrate the threshold on")
    return float(GRID[int(np.argmax(np.mean(curves, axis=0)))])
