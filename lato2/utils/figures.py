"""Deterministic PNG figures (previews, reconstructions) without pyplot's global state."""

from __future__ import annotations

import io

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def new_figure(width: float, height: float) -> Figure:
    """A figure on its own Agg canvas: importing or drawing never touches pyplot."""
    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def png_bytes(fig: Figure, dpi: int, legend: str | None = None, empty: bool = False) -> bytes:
    """PNG bytes with no Software/date metadata, so the same figure gives the same bytes
    (DVC hashes them). ``legend`` is a centred line at the top; ``empty`` adds a note."""
    if legend:
        fig.text(0.5, 0.97, legend, ha="center", fontsize=9)
    if empty:
        fig.text(0.5, 0.5, "no meshes", ha="center")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()


def unit_axes(fig: Figure, rows: int, cols: int, index: int, title: str):  # -> Axes3D
    """Subplot ``index`` (1-based) as a 3D view of the unit cube [-0.5, 0.5]^3, fixed camera."""
    ax = fig.add_subplot(rows, cols, index, projection="3d")
    for set_lim in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
        set_lim(-0.5, 0.5)
    ax.set_box_aspect((1, 1, 1), zoom=1.3)
    ax.view_init(elev=22, azim=-60)
    ax.set_axis_off()
    ax.set_title(title, fontsize=7)
    return ax
