"""Figure 6a style PNG: decoded vs true fine vertex cells, one 3D scatter per mesh.

Gray = correct (decoded and true), yellow = missing (true, not decoded), red = false positive.
Rendered with the Agg canvas (no pyplot state) and without software metadata, so the bytes
depend only on the inputs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lato2.grid import cell_centers
from lato2.utils.figures import new_figure, png_bytes, unit_axes
from lato2.vvae.evaluate import MeshResult

COLUMNS = 4
COLOURS = {"correct": "#8c8c8c", "missing": "#f2c200", "false positive": "#d62728"}


def _split(pred: np.ndarray, gt: np.ndarray) -> dict[str, np.ndarray]:
    """Cells of each class; rows compared as whole (x, y, z) triples."""
    p, g = {tuple(c) for c in pred.tolist()}, {tuple(c) for c in gt.tolist()}

    def arr(s: set) -> np.ndarray:
        return np.array(sorted(s), dtype=np.int64).reshape(-1, 3)

    return {"correct": arr(p & g), "missing": arr(g - p), "false positive": arr(p - g)}


def reconstruction_png(results: Sequence[MeshResult], res: int, dpi: int = 80) -> bytes:
    rows = max(1, -(-len(results) // COLUMNS))
    fig = new_figure(3.2 * COLUMNS, 3.4 * rows)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=0.86, wspace=0.0, hspace=0.15)
    for k, r in enumerate(results):
        title = f"{r.id[:40]}\nF1 {r.scores['vertex_f1']:.3f}"
        ax = unit_axes(fig, rows, COLUMNS, k + 1, title)
        for name, cells in _split(r.pred_cells, r.gt_cells).items():
            if len(cells):
                xyz = cell_centers(cells, res)
                ax.scatter(xyz[:, 0], xyz[:, 1], xyz[:, 2], s=1.5, c=COLOURS[name], label=name)
    legend = "gray: correct   yellow: missing   red: false positive"
    return png_bytes(fig, dpi, legend=legend, empty=not results)
