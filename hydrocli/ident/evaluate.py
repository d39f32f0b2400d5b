"""Fit % of several models on several data windows under every initial-condition convention."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hydrocli.ident.fit import fit_percent
from hydrocli.ident.model import CONVENTIONS, respond, zoh_coefficients

__all__ = ["Window", "simulate_window", "fit_table"]


@dataclass(frozen=True)
class Window:
    """A window ``sl`` of a record: input ``u`` [V] and measured sensor voltage ``y`` [V] of the
    whole record, sample time ``dt`` [s]."""

    u: np.ndarray
    y: np.ndarray
    dt: float
    sl: slice

    @property
    def y_win(self) -> np.ndarray:
        """The measured output on the window [V]."""
        return self.y[self.sl]


def simulate_window(num: np.ndarray, den: np.ndarray, w: Window, convention: str) -> np.ndarray:
    """Model output [V] on the window under an initial-condition ``convention`` (see
    :func:`~.model.respond`)."""
    b, a = zoh_coefficients(num, den, w.dt)
    with np.errstate(all="ignore"):
        if convention == "carried":
            return respond(b, a, w.u[: w.sl.stop], convention="carried", start=w.sl.start)
        return respond(b, a, w.u[w.sl], w.y_win, convention)


def fit_table(
    models: dict[str, tuple[np.ndarray, np.ndarray]], windows: dict[str, Window]
) -> dict[str, dict[str, dict[str, float | None]]]:
    """``{model: {window: {convention: fit %}}}``, rounded to 3 decimals (``None`` where the
    simulation overflows)."""
    table: dict = {}
    for m, (num, den) in models.items():
        table[m] = {}
        for wname, w in windows.items():
            row = {}
            for conv in CONVENTIONS:
                y_hat = simulate_window(num, den, w, conv)
                f = fit_percent(w.y_win, y_hat) if np.all(np.isfinite(y_hat)) else np.nan
                row[conv] = round(f, 3) if np.isfinite(f) else None
            table[m][wname] = row
    return table
