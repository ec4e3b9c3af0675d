"""A picture of edits: per edit, two views of its wireframe, the input's kept edges grey,
the edges of new faces red, the boundary edges (what is still open) green; Agg canvas, no
metadata (`lato2.utils.figures`), so the bytes depend only on the edits."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from lato2.edit.merge import Edit
from lato2.edit.quality import boundary_edges
from lato2.mesh.polymesh import PolyMesh
from lato2.utils.figures import new_figure, png_bytes, unit_axes

VIEWS = (-60.0, 60.0)  # azimuths: front-left and front-right
PER_ROW = 2  # edits side by side


def _edges(mesh: PolyMesh, faces: np.ndarray) -> np.ndarray:
    polys = [p for p, k in zip(mesh.polygons(), faces, strict=True) if k]
    return PolyMesh.from_polygons(mesh.vertices, polys).edges() if polys else np.zeros((0, 2), int)


def edits_png(edits: Sequence[tuple[str, Edit]], dpi: int = 70) -> bytes:
    """``PER_ROW`` edits a row, each ``(title, edit)`` in its own unit box (centred and
    scaled by its bounding box), in two views side by side."""
    rows, cols = max(1, -(-len(edits) // PER_ROW)), PER_ROW * len(VIEWS)
    fig = new_figure(2.6 * cols, 2.6 * rows)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=1.0 - 0.5 / rows, hspace=0.15)
    for k, (title, edit) in enumerate(edits):
        m = edit.mesh
        lo, hi = m.vertices.min(0), m.vertices.max(0)
        x = (m.vertices - (lo + hi) / 2) / max(float((hi - lo).max()), 1e-12)
        layers = (
            (_edges(m, ~edit.new), "#909090", 0.3),
            (_edges(m, edit.new), "#d62728", 0.4),
            (boundary_edges(m), "#2ca02c", 1.2),
        )
        for j, azim in enumerate(VIEWS):
            ax = unit_axes(fig, rows, cols, len(VIEWS) * k + j + 1, title if j == 0 else "")
            ax.view_init(elev=22, azim=azim)
            for e, colour, width in layers:
                if len(e):
                    ax.add_collection3d(Line3DCollection(x[e], colors=colour, linewidths=width))
    legend = "grey: kept input edges, red: new faces, green: still open"
    return png_bytes(fig, dpi, legend=legend, empty=not edits)
