"""Settling time on a band that sensor noise alone cannot cross.

A 2 % band about a step that is only a couple of noise standard deviations wide is crossed by
the noise itself, long after the transient has died: the "settling time" then measures the
noise.  Here the band is ``max(2 %, k sigma / |step|)``: ``sigma`` is the output's scatter
measured over the second half of the record (a straight line through it removed, so a slow
residual drift is not taken for noise) and ``k`` (tune's default 5) puts a noise-only crossing
of the band at about 6e-7 per sample.  Without noise the band is the usual 2 % one and the number is
:func:`hydrocli.control.metrics.step_metrics`'s ``settling_time_2``.
"""

from __future__ import annotations

import math

import numpy as np

from hydrocli.control.metrics import TAIL

__all__ = ["BASE_BAND", "noise_sigma", "band", "band_settling"]

#: The band without noise: 2 % of the step.
BASE_BAND = 0.02

#: Fraction of a record whose scatter is taken as the noise.
NOISE_TAIL = 0.5


def noise_sigma(y: np.ndarray, tail: float = NOISE_TAIL) -> float:
    """Standard deviation of the end of a record about a straight line through it.

    Parameters
    ----------
    y : numpy.ndarray
        The output (any unit).
    tail : float, optional
        Fraction of the record used (its end).

    Returns
    -------
    float
        In the unit of ``y``; 0 for fewer than 4 samples.
    """
    y = np.asarray(y, dtype=float)
    m = max(0, int(round(tail * y.size)))
    z = y[y.size - m :]
    z = z[np.isfinite(z)]
    if z.size < 4:
        return 0.0
    k = np.arange(z.size, dtype=float)
    fit = np.polyval(np.polyfit(k, z, 1), k)
    return float(np.std(z - fit))


def band(step: float, sigma: float, k: float) -> float:
    """The settling band as a fraction of the step: ``max(2 %, k sigma / |step|)``.

    Parameters
    ----------
    step : float
        Step size (unit of the output).
    sigma : float
        Output noise standard deviation (same unit).
    k : float
        Band half-width in noise standard deviations.

    Returns
    -------
    float
    """
    if step == 0.0 or not math.isfinite(step):
        return BASE_BAND
    return max(BASE_BAND, k * sigma / abs(step))


def band_settling(t: np.ndarray, y: np.ndarray, y0: float, yf: float, width: float) -> float:
    """Time after ``t[0]`` from which ``|y - yf| < width |yf - y0|`` holds to the end.

    The same rule as :func:`hydrocli.control.metrics.step_metrics` (the band must hold for at
    least the record's last 5 %, else NaN).

    Parameters
    ----------
    t, y : numpy.ndarray
        Times [s] and output from the step on.
    y0, yf : float
        Output before the step and its target.
    width : float
        Band half-width as a fraction of the step.

    Returns
    -------
    float
        [s]; NaN when it does not settle.
    """
    step = yf - y0
    if step == 0.0 or not math.isfinite(step) or len(y) < 2:
        return math.nan
    z = (np.asarray(y, dtype=float) - yf) / abs(step)
    outside = np.flatnonzero(~(np.abs(z) < width))
    first_in = 0 if outside.size == 0 else int(outside[-1]) + 1
    if first_in >= z.size - max(1, int(round(TAIL * z.size))) + 1:
        return math.nan
    return float(t[first_in] - t[0])
