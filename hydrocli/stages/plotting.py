"""Figure helpers shared by the stages: where a step response stops changing, and long
records drawn whole beside a zoomed window (a 10 s record at 1 kHz is solid ink otherwise).
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

__all__ = [
    "ZOOMABLE",
    "CONTROLLER_COLOURS",
    "controller_colour",
    "active_end",
    "zoom_window",
    "whole_and_zoom",
]

#: One colour per controller in every figure (tune's and bench's): the colour-blind-safe
#: Okabe-Ito palette, the shipped controllers first.
CONTROLLER_COLOURS: dict[str, str] = {
    "pid": "#0072B2",  # blue
    "optimised": "#D55E00",  # vermilion
    "bppid": "#009E73",  # bluish green
}
_MORE = ("#CC79A7", "#E69F00", "#56B4E9", "#F0E442", "#000000")


def controller_colour(name: str) -> str:
    """The hex colour of a controller (``pid``, ``optimised``, ``bppid`` or a manifest's own) in
    every figure; other names get one of the remaining palette colours, the same for the same
    name in every figure and run.
    """
    if name in CONTROLLER_COLOURS:
        return CONTROLLER_COLOURS[name]
    return _MORE[zlib.crc32(name.encode()) % len(_MORE)]


#: Figures the HTML report shows with a wheel magnifier (time series and Bode plots: a
#: long record or a fast transient is worth a close look); the runner writes them as SVG too,
#: the report embeds that.  The others are plain images.
ZOOMABLE: dict[str, frozenset[str]] = {
    "pressure_sweep": frozenset({"step_responses"}),
    "orthogonal": frozenset({"step_responses"}),
    "datagen": frozenset({"input_output"}),
    "identify": frozenset({"fit_raw", "windows", "fit_windows", "residuals", "bode_audit"}),
    "tune": frozenset(
        {"step_responses", "step_responses_full", "bppid_gains", "scenarios", "loop_bode"}
    ),
    "bench": frozenset({"response", "tracking_error", "valve_command", "versus_prediction"}),
}


def active_end(t: np.ndarray, signals: Sequence[np.ndarray], tol: float = 0.005) -> float:
    """The time [s] after which every signal stays within ``tol`` of its span around its final
    value (non-finite samples count as changing).

    Plus a quarter of the transient (at least 5 samples) as margin, capped at the record's end:
    the time-axis limit that shows the whole transient and a little of the steady state.
    """
    t = np.asarray(t, dtype=float)
    last = 0
    for y in signals:
        y = np.asarray(y, dtype=float)
        finite = y[np.isfinite(y)]
        if finite.size == 0:
            return float(t[-1])
        span = float(np.ptp(finite)) or 1.0
        moving = np.flatnonzero(~np.isfinite(y) | (np.abs(y - y[-1]) > tol * span))
        last = max(last, int(moving[-1]) + 1 if moving.size else 0)
    if last >= len(t) - 1:
        return float(t[-1])
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    end = t[last] + max(0.25 * (t[last] - t[0]), 5 * dt)
    return float(min(t[-1], end))


def zoom_window(t: np.ndarray, width: float | None = None) -> tuple[float, float]:
    """A window (start, end) [s] of a long record worth a close look: ``width`` (default: a tenth
    of the record, at most 1 s) centred at 35 % of it.
    """
    t0, t1 = float(t[0]), float(t[-1])
    w = min(width or min(1.0, (t1 - t0) / 10), t1 - t0)
    start = min(max(t0, t0 + 0.35 * (t1 - t0) - w / 2), t1 - w)
    return start, start + w


def whole_and_zoom(
    panels: Sequence[tuple[Any, ...]],
    t: np.ndarray,
    title: str,
    window: tuple[float, float] | None = None,
) -> Any:
    """One row per panel: the whole record on the left, a zoomed window on the right.

    Each panel is ``(draw, ylabel)`` or ``(draw, ylabel, t)``: ``draw(ax)`` draws its lines, a
    third element is the panel's own time axis (a row of another record gets its own window);
    ``window`` [s] defaults to :func:`zoom_window` of each row's time axis.
    """
    fig = Figure(figsize=(11, 2.4 * len(panels) + 0.6), layout="constrained")
    axes = fig.subplots(len(panels), 2, squeeze=False, width_ratios=(3, 2))
    for panel, (whole, near) in zip(panels, axes, strict=True):
        draw: Callable[[Any], None] = panel[0]
        a, b = window or zoom_window(panel[2] if len(panel) > 2 else t)
        for ax in (whole, near):
            draw(ax)
            ax.grid(True, alpha=0.3)
        whole.set_ylabel(panel[1])
        if whole.get_legend() is not None:  # the legend once, beside the close-up
            whole.get_legend().remove()
        whole.axvspan(a, b, color="0.5", alpha=0.18, lw=0)
        near.set_xlim(a, b)
        near.set_title(f"window {a:.3g}-{b:.3g} s", fontsize=9)
        _fit_y(near, a, b)
    axes[0, 0].set_title("whole record (grey: the window on the right)", fontsize=9)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(title, fontsize=10)
    return fig


def _fit_y(ax: Any, a: float, b: float) -> None:
    """Y limits from what the lines show inside [a, b]."""

    lo, hi = np.inf, -np.inf
    for line in ax.get_lines():
        x, y = (np.asarray(v, dtype=float) for v in line.get_data())
        if x.shape != y.shape:
            continue
        inside = y[(x >= a) & (x <= b) & np.isfinite(y)]
        if inside.size:
            lo, hi = min(lo, inside.min()), max(hi, inside.max())
    if np.isfinite(lo) and np.isfinite(hi):
        pad = 0.08 * (hi - lo) or 1e-9 + 0.05 * abs(hi)
        ax.set_ylim(lo - pad, hi + pad)
