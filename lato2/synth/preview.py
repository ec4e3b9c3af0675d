"""Wireframe contact sheet of generated meshes: polygon edges, so quads show as quads."""

from __future__ import annotations

import io
from collections.abc import Sequence

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from lato2.mesh.polymesh import PolyMesh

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
    fig = Figure(figsize=(3.2 * COLUMNS, 3.4 * rows))
    FigureCanvasAgg(fig)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=0.95, wspace=0.0, hspace=0.15)
    for k, (mesh, title) in enumerate(zip(meshes, titles, strict=True)):
        ax = fig.add_subplot(rows, COLUMNS, k + 1, projection="3d")
        segs = mesh.vertices[mesh.edges()]
        ax.add_collection3d(Line3DCollection(segs, linewidths=0.3, colors="#1f4e79"))
        ax.set_xlim(-0.5, 0.5)
        ax.set_ylim(-0.5, 0.5)
        ax.set_zlim(-0.5, 0.5)
        ax.set_box_aspect((1, 1, 1), zoom=1.3)
        ax.view_init(elev=22, azim=-60)
        ax.set_axis_off()
        ax.set_title(_clip(title), fontsize=7)
    if not meshes:
        fig.text(0.5, 0.5, "no meshes", ha="center")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()
