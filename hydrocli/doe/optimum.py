"""Is a fitted minimum an optimum of the data, or an artefact of the fit?

A polynomial fitted to a swept response always has a vertex (degree 2) or stationary points
(degree 3 and up), and one of them can land inside the swept range even when the data have
no minimum there: data that fall monotonically are fitted by a convex parabola whose vertex
sits short of the last point.  :func:`judge_minimum` compares the fitted minimum with what the
data themselves show -- their trend over the range and whether their best point is bracketed
by higher points on both sides -- and labels it:

``supported``
    the data have an interior minimum (higher points on both sides, by more than the
    tolerance) and the fitted minimum lies within one grid spacing of it;
``displaced``
    the data have a minimum, but the fitted one lies more than a grid spacing away from it;
``at edge``
    the data are best at an end of the range and so is the fit: there is no optimum inside
    the range, only a direction in which to extend it;
``spurious``
    the data are monotone (or flat) within the tolerance, yet the fit reports an interior
    minimum -- or the data are flat, so no point is better than another.

A fitted minimum of an error that keeps falling answers "which pressure?" with "the highest",
which a user cannot act on: more pressure always tracks better and always costs more hydraulic
power, throttling heat, noise and wear.  :func:`recommend_within_best` and
:func:`recommend_error_power` state the trade-off instead and have an interior answer whenever
the returns diminish:

``within_best``
    the lowest pressure whose error is within ``fraction`` of the best achieved over the range
    (the data interpolated monotonically, :class:`scipy.interpolate.PchipInterpolator`);
``error_power``
    the pressure minimising ``error x power^weight``: with ``weight = 1`` the point past which
    a 1 % rise in hydraulic power buys less than 1 % less error.

Pure functions of arrays: no units, no files.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.interpolate import PchipInterpolator

__all__ = [
    "SUPPORTED",
    "DISPLACED",
    "AT_EDGE",
    "SPURIOUS",
    "MinimumVerdict",
    "trend",
    "judge_minimum",
    "Recommendation",
    "recommend_within_best",
    "recommend_error_power",
    "edge_of",
]

SUPPORTED = "supported"
DISPLACED = "displaced"
AT_EDGE = "at edge"
SPURIOUS = "spurious"


def trend(y: Any, tolerance: float = 0.0) -> str:
    """The trend of ``y`` over its (sorted) abscissa, steps within ``tolerance`` read as ties.

    ``"flat"`` (the whole spread is within the tolerance), ``"falling"`` (no step rises by more
    than the tolerance and the last value is below the first by more than it), ``"rising"`` (the
    mirror image), or ``"no"`` (neither: the data turn).
    """
    y = np.asarray(y, dtype=float)
    if y.size < 2 or float(np.ptp(y)) <= tolerance:
        return "flat"
    d = np.diff(y)
    if np.all(d <= tolerance) and y[-1] < y[0] - tolerance:
        return "falling"
    if np.all(d >= -tolerance) and y[-1] > y[0] + tolerance:
        return "rising"
    return "no"


@dataclass(frozen=True)
class MinimumVerdict:
    """What the data say about a fitted minimum.

    Attributes
    ----------
    verdict : str
        :data:`SUPPORTED`, :data:`DISPLACED`, :data:`AT_EDGE` or :data:`SPURIOUS`.
    trend : str
        The data's trend (:func:`trend`).
    fitted : float
        Abscissa of the fitted minimum.
    fitted_interior : bool
        Whether the fitted minimum lies strictly inside the range.
    data_best : float
        Abscissa of the data's least value.
    bracket : float
        How far the data rise above their least value on the lower of its two sides (0 when
        the least value is at an end); unit of the data.
    distance : float
        ``|fitted - data_best|``.
    spacing : float
        The grid spacing beside the data's best point (the larger neighbouring gap).
    tolerance : float
        The tolerance used (unit of the data).
    reason : str
        The verdict in one sentence.
    """

    verdict: str
    trend: str
    fitted: float
    fitted_interior: bool
    data_best: float
    bracket: float
    distance: float
    spacing: float
    tolerance: float
    reason: str

    @property
    def spurious(self) -> bool:
        """True when the fitted minimum is an artefact of the fit."""
        return self.verdict == SPURIOUS

    def as_dict(self) -> dict[str, Any]:
        """The verdict as plain JSON-able values."""
        return asdict(self)


def _bracket(y: np.ndarray, k: int) -> float:
    left = float(np.max(y[:k]) - y[k]) if k > 0 else 0.0
    right = float(np.max(y[k + 1 :]) - y[k]) if k < y.size - 1 else 0.0
    return min(left, right)


def _spacing(x: np.ndarray, k: int) -> float:
    gaps = np.diff(x)
    near = [gaps[i] for i in (k - 1, k) if 0 <= i < gaps.size]
    return float(max(near)) if near else 0.0


def _end(x: np.ndarray, v: float) -> str:
    """Which end of the sorted grid ``x`` the value ``v`` is nearer: ``"low"`` or ``"high"``."""
    return "high" if x[-1] - v <= v - x[0] else "low"


def judge_minimum(
    x: Any,
    y: Any,
    fitted: float,
    tolerance: float = 0.0,
    *,
    scale: float = 1.0,
    unit: str = "",
) -> MinimumVerdict:
    """Judge the fitted minimum ``fitted`` of data ``y(x)`` (any order, at least two points)
    against the data themselves.

    Differences of ``y`` up to ``tolerance`` are ties, not steps; ``scale`` and ``unit`` are how
    the reason shows abscissae (``scale=1e-6, unit="MPa"`` for pascals).
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1 or x.size < 2:
        raise ValueError("judge_minimum needs two equally long 1-D arrays of 2 or more points")
    order = np.argsort(x, kind="stable")
    x, y = x[order], y[order]
    tol = float(max(tolerance, 0.0))
    t = trend(y, tol)
    k = int(np.argmin(y))
    span = float(x[-1] - x[0])
    interior = bool(min(fitted - x[0], x[-1] - fitted) > 1e-6 * span)
    bracket = _bracket(y, k)
    distance = abs(float(fitted) - float(x[k]))
    spacing = _spacing(x, k)
    verdict = _verdict(t, interior, bracket > tol, distance <= spacing * (1 + 1e-9))

    def at(v: float) -> str:
        return f"{v * scale:.4g} {unit}".strip()

    reasons = {
        SUPPORTED: f"the data have a minimum near {at(x[k])} (higher on both sides) and the "
        f"fitted minimum at {at(fitted)} lies within one grid step of it",
        DISPLACED: f"the data's best point is {at(x[k])}, but the fitted minimum at "
        f"{at(fitted)} lies {at(distance)} from it, more than the grid step {at(spacing)}",
        AT_EDGE: f"the fitted minimum is at the {_end(x, fitted)} end of the range "
        f"({at(fitted)}), the data's best point at {at(x[k])}"
        + ("" if k in (0, x.size - 1) else " (not clearly below its neighbours)")
        + ": no optimum inside the range",
        SPURIOUS: (
            "the data are flat within the tolerance: no point of the range is better"
            if t == "flat"
            else f"the data are {t} over the whole range (best at {at(x[k])}), yet the fit "
            f"puts a minimum at {at(fitted)}: an artefact of the polynomial, not of the data"
        ),
    }
    return MinimumVerdict(
        verdict,
        t,
        float(fitted),
        interior,
        float(x[k]),
        bracket,
        distance,
        spacing,
        tol,
        reasons[verdict],
    )


def _verdict(t: str, interior: bool, bracketed: bool, near: bool) -> str:
    if t == "flat":
        return SPURIOUS
    if t in ("falling", "rising"):
        return SPURIOUS if interior else AT_EDGE
    if bracketed:
        return SUPPORTED if near else DISPLACED
    return DISPLACED if interior and not near else AT_EDGE


# --------------------------------------------------------------------------- recommendations
WITHIN_BEST = "within_best"
ERROR_POWER = "error_power"


@dataclass(frozen=True)
class Recommendation:
    """A pressure recommended by a stated trade-off rule.

    Attributes
    ----------
    rule : str
        :data:`WITHIN_BEST` or :data:`ERROR_POWER`.
    parameter : float
        The rule's parameter (the fraction, or the power's weight).
    pressure : float
        The recommended abscissa.
    error : float
        The (interpolated) error there, unit of the data.
    best_error, best_pressure : float
        The least interpolated error over the range and where it is.
    edge : str
        ``""`` (interior), ``"low"`` or ``"high"``: within half a grid step of that end.
    reason : str
        The recommendation in one sentence.
    """

    rule: str
    parameter: float
    pressure: float
    error: float
    best_error: float
    best_pressure: float
    edge: str
    reason: str

    def as_dict(self) -> dict[str, Any]:
        """The recommendation as plain JSON-able values."""
        return asdict(self)


def edge_of(x: Any, value: float) -> str:
    """``"low"``/``"high"`` if ``value`` lies within half the largest grid step of that end of
    ``x``, else ``""``."""
    x = np.sort(np.asarray(x, dtype=float))
    half = 0.5 * float(np.max(np.diff(x))) if x.size > 1 else 0.0
    if value - x[0] < half:
        return "low"
    if x[-1] - value < half:
        return "high"
    return ""


def _dense(x: Any, y: Any, n_eval: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1 or x.size < 2:
        raise ValueError("a recommendation needs two equally long 1-D arrays of 2 or more points")
    order = np.argsort(x, kind="stable")
    x, y = x[order], y[order]
    fine = np.linspace(x[0], x[-1], n_eval)
    return x, y, fine, PchipInterpolator(x, y)(fine)


def recommend_within_best(
    x: Any, y: Any, fraction: float, *, n_eval: int = 2001, scale: float = 1.0, unit: str = ""
) -> Recommendation:
    """The lowest ``x`` whose error ``y`` is within ``fraction`` (0.1: 10 %) of the least error over
    the range, searched on ``n_eval`` points of a monotone interpolation.
    """
    xs, _, fine, yf = _dense(x, y, n_eval)
    k = int(np.argmin(yf))
    best = float(yf[k])
    ok = np.nonzero(yf <= best + fraction * abs(best))[0]
    i = int(ok[0])
    edge = edge_of(xs, float(fine[i]))
    at = f"{fine[i] * scale:.4g} {unit}".strip()
    reason = (
        f"the lowest pressure whose error is within {fraction:.0%} of the best "
        f"({best:.4g} at {fine[k] * scale:.4g} {unit}) is {at}"
    )
    return Recommendation(
        WITHIN_BEST,
        float(fraction),
        float(fine[i]),
        float(yf[i]),
        best,
        float(fine[k]),
        edge,
        reason + _edge_words(edge),
    )


def recommend_error_power(
    x: Any,
    y: Any,
    power: Any,
    weight: float = 1.0,
    *,
    n_eval: int = 2001,
    scale: float = 1.0,
    unit: str = "",
) -> Recommendation:
    """The ``x`` minimising ``error x power^weight`` (``power``: positive, e.g. hydraulic power [W],
    interpolated linearly); weight 1 trades 1 % of power against 1 % of error.
    """
    xs, _, fine, yf = _dense(x, y, n_eval)
    order = np.argsort(np.asarray(x, dtype=float), kind="stable")
    pw = np.interp(fine, xs, np.asarray(power, dtype=float)[order])
    cost = yf * (pw / float(np.max(pw))) ** weight
    i = int(np.argmin(cost))
    k = int(np.argmin(yf))
    edge = edge_of(xs, float(fine[i]))
    reason = (
        f"error x power^{weight:g} is least at {fine[i] * scale:.4g} {unit}".rstrip()
        + ": above it a 1 % rise in hydraulic power buys less than "
        f"{weight:g} % less error"
    )
    return Recommendation(
        ERROR_POWER,
        float(weight),
        float(fine[i]),
        float(yf[i]),
        float(yf[k]),
        float(fine[k]),
        edge,
        reason + _edge_words(edge),
    )


def _edge_words(edge: str) -> str:
    if edge == "high":
        return (
            " -- at the top of the range: the error still falls steeply there; extend the "
            "range upward (the returns have not diminished yet)"
        )
    if edge == "low":
        return (
            " -- at the bottom of the range: the lowest pressure already performs as well; "
            "a lower one may do (extend the range downward if the load allows)"
        )
    return ""
