"""Figures as reproducible bytes (no timestamps or version metadata) and their atomic save."""

from __future__ import annotations

import io
import sys
from pathlib import Path
from typing import Any

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg

from hydrocli.artefacts.files import (
    _atomic,
)

#: Figure formats: matplotlib's metadata entries that would carry a time or a version (left
#: out, so that the same figure gives the same bytes).
FIGURE_METADATA: dict[str, dict[str, None]] = {
    "png": {"Software": None},
    "svg": {"Date": None, "Creator": None},
    "pdf": {"CreationDate": None, "ModDate": None, "Producer": None, "Creator": None},
}


def figure_bytes(fig: Any, fmt: str = "png", dpi: int = 110, salt: str = "hydrocli") -> bytes:
    """A matplotlib figure as PNG, SVG or PDF bytes, without timestamps or version metadata.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    fmt : {"png", "svg", "pdf"}
        Format.
    dpi : int, optional
        Resolution of a PNG [dots per inch].
    salt : str, optional
        Seeds the element ids of an SVG (give each figure of one page its own).

    Returns
    -------
    bytes
    """

    lay_out_once(fig, dpi)
    buf = io.BytesIO()
    with matplotlib.rc_context({"svg.hashsalt": salt}):
        fig.savefig(buf, format=fmt, dpi=dpi, metadata=FIGURE_METADATA[fmt])
    return buf.getvalue()


def lay_out_once(fig: Any, dpi: int = 110) -> None:
    """Run a figure's layout engine (constrained, tight) once, then fix the axes where it put
    them.

    ``savefig`` of a figure with a layout engine draws it twice (a dry run for the layout,
    then the real one), and again for every further format; laid out once, each save is one
    draw.  The layout is computed on an Agg canvas at ``dpi``, as a PNG save would.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure (changed in place: it has no layout engine afterwards).
    dpi : int, optional
        Resolution the layout is computed at [dots per inch].
    """

    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    engine = fig.get_layout_engine()
    if engine is None:
        return
    fig.dpi = dpi
    engine.execute(fig)
    # no engine at all ("none" would leave a placeholder, and savefig dry-runs any engine)
    with matplotlib.rc_context(
        {"figure.autolayout": False, "figure.constrained_layout.use": False}
    ):
        fig.set_layout_engine(None)


def save_figure(fig: Any, path: Path, dpi: int = 110, close: bool = True) -> None:
    """Save a matplotlib figure (format from the suffix: .png, .svg, .pdf) reproducibly.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : pathlib.Path
        Destination (written atomically).
    dpi : int, optional
        Resolution [dots per inch].
    close : bool, optional
        Close the figure afterwards (False to save it in another format next).
    """
    fmt = Path(path).suffix.lstrip(".").lower()
    data = figure_bytes(fig, fmt, dpi, salt=Path(path).stem)
    with _atomic(path) as tmp:
        tmp.write_bytes(data)
    plt = sys.modules.get("matplotlib.pyplot")  # only a pyplot figure needs closing
    if close and plt is not None:
        plt.close(fig)
