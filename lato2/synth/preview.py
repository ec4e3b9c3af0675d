"""Wireframe contact sheet of generated meshes: polygon edges, so quads show as quads."""

from __future__ import annotations

from collections.abc import Sequence

from mpl_toolkits.mplot3d.art3d import Line3DCollection

from lato2.mesh.polymesh import PolyMesh
from lato2.utils.figures import new_figure, png_bytes, unit_axes

COLUMNS = 4
TITLE_CHARS = 44


def _clip(title: str) -> str:
    return "\n".join(
        t if len(t) <= TITLE_CHARS else t[: TITLE_CHARS - 3] + "..." for t in title.splitlines()
    )


def preview_png(meshes: Sequence[PolyMesh], titles: Sequence[str], dpi: int = 80) -> bytes:
    """PNG bytes; deterministic (fixed view, no software metadata).

    Renders with the Agg canvas directly (no pyplot), so importing this never changes the
    caller's matplotlib backend or global figure state.
    """
    if len(titles) != len(meshes):
        raise ValueError("one title per mesh")
    rows = max(1, -(-len(meshes) // COLUMNS))
    fig = new_figure(3.2 * COLUMNS, 3.4 * rows)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=0.95, wspace=0.0, hspace=0.15)
    for k, (mesh, title) in enumerate(zip(meshes, titles, strict=True)):
        ax = unit_axes(fig, rows, COLUMNS, k + 1, _clip(title))
        segs = mesh.vertices[mesh.edges()]
        ax.add_collection3d(Line3DCollection(segs, linewidths=0.3, colors="#1f4e79"))
    return png_bytes(fig, dpi, empty=not meshes)
