"""Wireframe PNG of T-VAE reconstructions: the true mesh next to the decoded edge set.

Left of each pair: the ground-truth edges (gray). Right: the predicted edges, gray where
correct, red where extra (predicted, not true), with the missing true edges in orange.
A fixed 3D view, the Agg canvas (no pyplot state) and no software metadata make the bytes
depend only on the inputs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from lato2.tvae.evaluate import MeshResult
from lato2.tvae.knn import pair_keys
from lato2.utils.figures import new_figure, png_bytes, unit_axes

PAIRS_PER_ROW = 2  # meshes per row; each takes two panels
COLOURS = {"correct": "#8c8c8c", "missing": "#ff8c00", "extra": "#d62728"}


def edge_classes(pred: np.ndarray, gt: np.ndarray, n: int) -> dict[str, np.ndarray]:
    """Rows of ``pred``/``gt`` ([*,2], i<j) split into correct, missing and extra edges."""
    kp, kg = pair_keys(pred[:, 0], pred[:, 1], n), pair_keys(gt[:, 0], gt[:, 1], n)
    hit = np.isin(kp, kg)
    return {"correct": pred[hit], "missing": gt[~np.isin(kg, kp)], "extra": pred[~hit]}


def _panel(fig: Figure, pos: int, rows: int, v: np.ndarray, layers: dict, title: str) -> None:
    ax = unit_axes(fig, rows, 2 * PAIRS_PER_ROW, pos, title)
    for name, edges in layers.items():
        if len(edges):
            segs = v[edges]  # [E,2,3]
            width = 0.3 if name == "correct" else 0.7
            ax.add_collection3d(Line3DCollection(segs, colors=COLOURS[name], linewidths=width))


def wireframe_png(results: Sequence[MeshResult], dpi: int = 80) -> bytes:
    """One (truth, reconstruction) panel pair per result; a placeholder text when empty."""
    rows = max(1, -(-len(results) // PAIRS_PER_ROW))
    fig = new_figure(3.0 * 2 * PAIRS_PER_ROW, 3.2 * rows)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=0.9, wspace=0.0, hspace=0.15)
    for k, r in enumerate(results):
        classes = edge_classes(r.pred_edges, r.gt_edges, len(r.vertices))
        s = r.scores
        _panel(fig, 2 * k + 1, rows, r.vertices, {"correct": r.gt_edges}, f"{r.id[:36]}\ntruth")
        title = f"edge F1 {s['edge_f1']:.3f}  face F1 {s['face_f1']:.3f}\nreconstruction"
        _panel(fig, 2 * k + 2, rows, r.vertices, classes, title)
    legend = "gray: correct edge   orange: missing edge   red: extra edge"
    return png_bytes(fig, dpi, legend=legend, empty=not results)
