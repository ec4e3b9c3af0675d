"""gallery.png of the `generate` stage: one row per mesh, the condition points, our
wireframe and the ground-truth wireframe, in the fixed 3D view of `lato2.utils.figures`
(Agg canvas, no metadata: the bytes depend only on the inputs)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from lato2.mesh.polymesh import PolyMesh
from lato2.utils.figures import new_figure, png_bytes, unit_axes

MAX_POINTS = 2048  # condition points drawn per panel


@dataclass(frozen=True)
class GalleryRow:
    id: str
    points: np.ndarray  # condition [P,3]
    ours: PolyMesh
    truth: PolyMesh
    title: str  # our scores


def _wire(ax, mesh: PolyMesh) -> None:  # noqa: ANN001 (Axes3D)
    e = mesh.edges()
    if len(e):
        ax.add_collection3d(Line3DCollection(mesh.vertices[e], colors="#404040", linewidths=0.3))


def gallery_png(rows: Sequence[GalleryRow], dpi: int = 70) -> bytes:
    height = 3.0 * max(1, len(rows))
    fig = new_figure(3.0 * 3, height)
    # the legend line sits at 97% of the height (`png_bytes`); the first row's two-line
    # titles need about half an inch below it
    fig.subplots_adjust(
        left=0.0, right=1.0, bottom=0.0, top=0.97 - 0.5 / height, wspace=0.0, hspace=0.12
    )
    for k, r in enumerate(rows):
        ax = unit_axes(fig, len(rows), 3, 3 * k + 1, f"{r.id[:36]}\ncondition")
        p = r.points[:: max(1, len(r.points) // MAX_POINTS)]
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=0.3, c="#1f77b4", depthshade=False)
        _wire(unit_axes(fig, len(rows), 3, 3 * k + 2, f"ours: {r.title}"), r.ours)
        _wire(
            unit_axes(fig, len(rows), 3, 3 * k + 3, f"truth: {len(r.truth.vertices)} vertices"),
            r.truth,
        )
    return png_bytes(fig, dpi, legend="condition points | ours | ground truth", empty=not rows)
