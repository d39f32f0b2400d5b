"""Step-response metrics measured relative to the step's own initial and final values.

A force loop starts from a preload, not from zero, so every metric here is computed on the
excursion ``y - y0`` from the value ``y0`` held when the step is applied (time ``t_step``) towards
the final value ``yf``.  Times are measured from ``t_step``.

Rise and settling times are :func:`control.step_info`'s, of the excursion ``y - y0`` towards
``yf - y0``.  This module keeps its own arithmetic only where ``step_info`` is wrong for a
force loop or would move the artefacts' numbers (each case has a test in
tests/test_control_metrics.py):

- rise time: first sample at or beyond 10 % of the excursion to the first at or beyond 90 %
  (``step_info``; NaN where it raises because the response never gets there);
- settling time (2 % and 5 %): time of the first sample after the last sample outside the band
  ``|y - yf| < threshold * |yf - y0|`` (``step_info``), but only if the response stays inside
  that band for at least the last 5 % of the record, else NaN (``step_info`` calls a response
  settled that enters the band at its last sample); ``settled`` means the 2 % band is held;
- overshoot [%]: largest excursion beyond ``yf`` in the direction of the step, relative to the
  step size ``|yf - y0|``; 0 if the response never passes ``yf`` (computed here as
  ``(max z - 1) * 100`` on the normalised excursion ``z``: ``step_info``'s
  ``100 (max - yf) / yf`` rounds differently in the last bits);
- peak: the output value at the largest excursion from ``y0`` (``step_info``'s ``Peak`` is
  the excursion's size, without the preload); peak_time from ``t_step``;
- steady-state error: reference (``r`` if given, else ``yf``) minus the mean of the last 5 % of y;
- IAE = integral |e| dt, ITAE = integral (t - t_step) |e| dt over t >= t_step, trapezoidal,
  e = reference - y;
- control effort: integral |u| dt over t >= t_step [V s] (the L1 norm of the command; its
  peak |u| is ``control_peak``); NaN when ``u`` is not given.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import control
import numpy as np

__all__ = ["StepMetrics", "step_metrics", "summarise"]

#: Fraction of the record used to estimate the final value and to require "stays settled".
TAIL = 0.05


@dataclass(frozen=True)
class StepMetrics:
    """Metrics of one step response (times in s, overshoot in percent).

    The definitions are in the module docstring.  ``y`` is in the unit of the measured output
    (V or N); "unit of y" below means that unit.

    Parameters
    ----------
    rise_time : float
        10 % to 90 % of the excursion [s]; NaN if never reached.
    settling_time_2, settling_time_5 : float
        Time to stay within 2 % / 5 % of the step [s]; NaN if it does not settle.
    overshoot : float
        Largest excursion beyond ``yf``, relative to the step [%].
    peak : float
        Output at the largest excursion from ``y0`` (unit of y).
    peak_time : float
        When the peak occurs, from the step [s].
    steady_state_error : float
        Reference minus the mean of the last 5 % of y (unit of y).
    iae : float
        Integral of |e| dt (unit of y times s).
    itae : float
        Integral of (t - t_step) |e| dt (unit of y times s^2).
    control_effort : float
        Integral of |u| dt [V s]; NaN when ``u`` was not given.
    settled : bool
        Whether the response holds the 2 % band at the end of the record.
    y0, yf : float, optional
        Output held when the step is applied and the final value (unit of y).
    control_peak : float, optional
        Peak |u| [V]; NaN when ``u`` was not given.
    """

    rise_time: float
    settling_time_2: float
    settling_time_5: float
    overshoot: float
    peak: float
    peak_time: float
    steady_state_error: float
    iae: float
    itae: float
    control_effort: float
    settled: bool
    y0: float = 0.0
    yf: float = 0.0
    control_peak: float = math.nan

    def as_dict(self) -> dict:
        """Plain JSON-able dict (floats and a bool; NaN where a metric does not exist)."""
        return {k: (bool(v) if k == "settled" else float(v)) for k, v in asdict(self).items()}


def step_metrics(
    t: np.ndarray,
    y: np.ndarray,
    *,
    r: float | np.ndarray | None = None,
    y0: float | None = None,
    yf: float | None = None,
    u: np.ndarray | None = None,
    t_step: float | None = None,
) -> StepMetrics:
    """Measure a step response.

    Parameters
    ----------
    t, y : array_like
        Sample times [s] and the measured output (same length).
    r : float or array_like, optional
        Reference: a scalar, or the reference signal (its last value is the target).
    y0 : float, optional
        Initial value; default ``y`` at ``t_step``.
    yf : float, optional
        Final value; default the reference if given, else the mean of the last 5 % of ``y``.
    u : array_like, optional
        Controller output, for the control-effort metrics.
    t_step : float, optional
        Time the step is applied; default ``t[0]``.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape or t.ndim != 1 or t.size < 2:
        raise ValueError("t and y must be 1-D arrays of the same length (at least 2 samples)")
    t_step = float(t[0]) if t_step is None else float(t_step)
    k0 = int(np.searchsorted(t, t_step - 1e-12 * max(1.0, abs(t_step))))
    if k0 >= t.size - 1:
        raise ValueError(f"t_step={t_step} leaves fewer than 2 samples")
    ts, ys = t[k0:] - t_step, y[k0:]
    y_end = float(np.mean(ys[-_tail_len(ys.size) :]))
    ref = None if r is None else float(np.asarray(r, dtype=float).ravel()[-1])
    y0 = float(ys[0]) if y0 is None else float(y0)
    yf = (ref if ref is not None else y_end) if yf is None else float(yf)
    target = ref if ref is not None else yf
    e = (np.asarray(r, dtype=float)[k0:] if r is not None and np.ndim(r) == 1 else target) - ys
    step = yf - y0
    iae = float(np.trapezoid(np.abs(e), ts))
    itae = float(np.trapezoid(ts * np.abs(e), ts))
    effort, upeak = _effort(u, k0, ts)
    if step == 0.0 or not np.isfinite(step):  # no step: no times, no overshoot
        nan = math.nan
        sse = target - y_end
        return StepMetrics(nan, nan, nan, nan, float(ys[0]), 0.0, sse, iae, itae, effort, False,
                           y0, yf, upeak)  # fmt: skip
    x = ys - y0  # the excursion
    rise, ts2 = _step_info(ts, x, step, 0.02)
    _, ts5 = _step_info(ts, x, step, 0.05)
    settled = not math.isnan(ts2)
    z = math.copysign(1.0, step) * x / abs(step)  # normalised excursion: 0 -> 1
    over = max(0.0, float(z.max()) - 1.0) * 100.0
    ipk = int(np.argmax(np.abs(ys - y0)))
    return StepMetrics(
        rise_time=rise,
        settling_time_2=ts2,
        settling_time_5=ts5,
        overshoot=over,
        peak=float(ys[ipk]),
        peak_time=float(ts[ipk]),
        steady_state_error=target - y_end,
        iae=iae,
        itae=itae,
        control_effort=effort,
        settled=settled,
        y0=y0,
        yf=yf,
        control_peak=upeak,
    )


def _tail_len(n: int) -> int:
    return max(1, int(round(TAIL * n)))


def _step_info(ts: np.ndarray, x: np.ndarray, final: float, threshold: float) -> tuple:
    """Rise time and settling time of the excursion ``x`` towards ``final``, by
    :func:`control.step_info`; NaN where it raises (the 90 % is never reached) and a settling
    time only if the last 5 % of the record stays in the band."""
    try:
        info = control.step_info(x, T=ts, yfinal=final, SettlingTimeThreshold=threshold)
    except IndexError:  # no sample reaches 10 % or 90 %: it neither rises nor settles
        return math.nan, math.nan
    tail = x[-_tail_len(x.size) :] / final
    held = bool(np.all(np.abs(tail - 1.0) < threshold))
    return info["RiseTime"], info["SettlingTime"] if held else math.nan


def _effort(u: np.ndarray | None, k0: int, ts: np.ndarray) -> tuple[float, float]:
    if u is None:
        return math.nan, math.nan
    uu = np.abs(np.asarray(u, dtype=float)[k0:])
    return float(np.trapezoid(uu, ts)), float(uu.max())


def summarise(metrics: dict[str, StepMetrics]) -> dict[str, dict]:
    """JSON-able ``{name: metrics.as_dict()}`` in sorted order (for results tables).

    Parameters
    ----------
    metrics : dict of str to StepMetrics
        Name (e.g. controller) -> its metrics.
    """
    return {k: metrics[k].as_dict() for k in sorted(metrics)}
