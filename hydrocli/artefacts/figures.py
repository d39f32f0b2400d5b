"""Figures as reproducible bytes (no timestamps or version metadata) and their atomic save."""

from __future__ import annotations

import io
import sys
from pathlib import Path
from typing import Any

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg

from hydrocli.artefacts.files import _atomic

__all__ = [
    "FIGURE_METADATA",
    "figure_bytes",
    "lay_out_once",
    "save_figure",
]

#: Figure formats: matplotlib's metadata entries that would carry a time or a version (left
#: out, so that the same figure gives the same bytes).
FIGURE_METADATA: dict[str, dict[str, None]] = {
    "png": {"Software": None},
    "svg": {"Date": None, "Creator": None},
    "pdf": {"CreationDate": None, "ModDate": None, "Producer": None, "Creator": None},
}


def figure_bytes(fig: Any, fmt: str = "png", dpi: int = 110, salt: str = "hydrocli") -> bytes:
    """A matplotlib figure as PNG, SVG or PDF bytes, without timestamps or version metadata
    (``salt`` seeds an SVG's element ids: give each figure of one page its own).
    """
    lay_out_once(fig, dpi)
    buf = io.BytesIO()
    with matplotlib.rc_context({"svg.hashsalt": salt}):
        fig.savefig(buf, format=fmt, dpi=dpi, metadata=FIGURE_METADATA[fmt])
    return buf.getvalue()


def lay_out_once(fig: Any, dpi: int = 110) -> None:
    """Run a figure's layout engine once at ``dpi`` on an Agg canvas, then fix the axes where it
    put them (the figure has no layout engine afterwards).

    ``savefig`` with a layout engine draws twice (a dry run for the layout, then the real one),
    and again for every further format; laid out once, each save is one draw.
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
    """Save a figure reproducibly and atomically, the format from the suffix (.png, .svg, .pdf);
    ``close=False`` keeps it open to save in another format next.
    """
    fmt = Path(path).suffix.lstrip(".").lower()
    data = figure_bytes(fig, fmt, dpi, salt=Path(path).stem)
    with _atomic(path) as tmp:
        tmp.write_bytes(data)
    plt = sys.modules.get("matplotlib.pyplot")  # only a pyplot figure needs closing
    if close and plt is not None:
        plt.close(fig)
