"""Preprocessing of identification data, as the paper's "Select range" and the usual options.

Steps, in this order, each recorded in :attr:`Prepared.record`:

1. optional zero-phase low-pass on input *and* output (the same filter on both keeps the
   input-output relation of a linear model);
2. optional decimation: the input is block-averaged (its zero-order-hold equivalent for the
   integrating part of the plant), the output is sampled at the block starts;
3. estimation and validation windows ``[start, stop)`` in seconds;
4. offset removal: ``none``, ``initial`` (values at the record's first sample, the rest state)
   or ``mean`` (means over the estimation window).  One offset is applied to the whole record,
   so both windows are deviations from the same operating point and a state carried over from
   the record start stays meaningful.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import signal as sps

from hydrocli.signals import hold_mean

__all__ = ["Prepared", "window", "prepare"]

OFFSETS = ("none", "initial", "mean")


@dataclass
class Prepared:
    """The processed record (time [s], input and output [V] after decimation, sample time [s]),
    its two windows as slices of ``t``, and ``record``: what was done, JSON-able."""

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    dt: float
    estimation: slice
    validation: slice
    record: dict = field(default_factory=dict)


def window(t: np.ndarray, start: float, stop: float | None, name: str) -> slice:
    """Indices of ``start <= t < stop`` [s] (``stop=None``: to the end); ValueError if the
    window holds fewer than 10 samples."""
    eps = 1e-9 * (t[1] - t[0]) if t.size > 1 else 0.0
    i0 = int(np.searchsorted(t, start - eps, side="left"))
    i1 = t.size if stop is None else int(np.searchsorted(t, stop - eps, side="left"))
    if i1 - i0 < 10:
        raise ValueError(
            f"{name} window [{start}, {stop}) s holds {max(i1 - i0, 0)} samples of a record "
            f"spanning {t[0]:g}..{t[-1]:g} s (need at least 10)"
        )
    return slice(i0, i1)


def prepare(
    t: np.ndarray,
    u: np.ndarray,
    y: np.ndarray,
    estimation: tuple[float, float | None],
    validation: tuple[float, float | None],
    offset: str = "none",
    lowpass: float | None = None,
    lowpass_order: int = 4,
    decimate: int = 1,
) -> Prepared:
    """Apply the preprocessing steps (see the module docstring): windows ``(start, stop)`` [s]
    (``stop=None``: the record's end), ``lowpass`` corner [rad/s], one sample in ``decimate``."""
    t, u, y = (np.asarray(a, dtype=float) for a in (t, u, y))
    dt = float(t[1] - t[0])
    record: dict = {"sample_time_in": dt}
    if lowpass is not None:
        nyq = np.pi / dt
        if not 0 < lowpass < nyq:
            raise ValueError(f"lowpass corner {lowpass} rad/s must be below Nyquist {nyq:.4g}")
        sos = sps.butter(lowpass_order, lowpass / nyq, output="sos")
        u, y = sps.sosfiltfilt(sos, u), sps.sosfiltfilt(sos, y)
        record["lowpass"] = {"corner_rad_s": lowpass, "order": lowpass_order, "zero_phase": True}
    else:
        record["lowpass"] = None
    if decimate > 1:
        n = (t.size // decimate) * decimate
        u = hold_mean(u[:n], decimate)
        y = y[:n:decimate]
        t = t[:n:decimate]
        dt *= decimate
    record["decimate"] = int(decimate)
    record["sample_time"] = dt
    est = window(t, *estimation, "estimation")
    val = window(t, *validation, "validation")
    record["estimation"] = {
        "start_s": float(t[est][0]),
        "stop_s": float(t[est][-1] + dt),
        "samples": est.stop - est.start,
    }
    record["validation"] = {
        "start_s": float(t[val][0]),
        "stop_s": float(t[val][-1] + dt),
        "samples": val.stop - val.start,
    }
    if offset == "none":
        u0 = y0 = 0.0
    elif offset == "initial":
        u0, y0 = float(u[0]), float(y[0])
    elif offset == "mean":
        u0, y0 = float(u[est].mean()), float(y[est].mean())
    else:
        raise ValueError(f"offset must be one of {OFFSETS}, got {offset!r}")
    record["offset"] = {"method": offset, "u": u0, "y": y0}
    return Prepared(t, u - u0, y - y0, dt, est, val, record)
