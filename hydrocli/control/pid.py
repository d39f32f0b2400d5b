"""Discrete incremental PID (paper Eq. 19) and the sampled plant it closes the loop around.

The controller works on the force-sensor voltage error ``e = r - y`` [V] and returns the
servo-amplifier input voltage [V]:

    v(k) = v(k-1) + Kp [e(k) - e(k-1)] + Ki e(k) + Kd [d(k) - d(k-1)],   u(k) = sat(v(k))
    d(k) = a d(k-1) + (1 - a) [e(k) - e(k-1)],   a = T_f / (T_f + T_s)

With no derivative filter (``T_f = 0``) ``d(k) - d(k-1) = e(k) - 2 e(k-1) + e(k-2)``: exactly
Eq. 19 while the output is inside its limits.  The gains are per-sample gains of the
incremental form; the equivalent continuous PID ``Kp + Ki_c/s + Kd_c s`` at sample time ``T_s``
has ``Ki_c = Ki / T_s`` [1/s] and ``Kd_c = Kd T_s`` [s] (see ``docs/controllers.md``).

With ``delay=1`` (a one-sample computation delay) the output computed from ``y(k)`` is
applied at ``k + 1``: ``update`` returns the previous sample's result (0 V at the first).

Anti-windup is conditional integration: while ``v`` is beyond a limit and the error pushes it
further out, the ``Ki e(k)`` increment is skipped.  ``v`` is then the positional
``Kp e + I + Kd d`` with a clamped integral ``I``.  (The common alternative -- feeding back the
*saturated* ``u(k-1)`` -- loses the proportional action after a saturated step: the loop then
recovers at the pace of the integral alone, seconds for a small ``Ki``.)

The loop itself is closed in :mod:`hydrocli.control.closed_loop`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Protocol

import control
import numpy as np
from scipy import linalg, signal

from hydrocli.plant.linear import LinearModel, zoh

__all__ = [
    "DiscreteController",
    "check_delay",
    "derivative_pole",
    "PID",
    "discretise_models",
    "discretise_plant",
    "map_state",
]


class DiscreteController(Protocol):
    """What :func:`simulate_loop` needs from a controller (PID, BPPID)."""

    sample_time: float

    def reset(self) -> None:
        """Forget the signal history."""
        ...

    def update(self, r: float, y: float) -> float:
        """One sample: reference and measurement -> controller output.

        Parameters
        ----------
        r : float
            Reference [V].
        y : float
            Measured output [V].

        Returns
        -------
        float
            Controller output [V].
        """
        ...

    @property
    def gains(self) -> tuple[float, float, float]:
        """The per-sample gains (kp, ki, kd) in use."""
        ...


def check_delay(delay: int) -> int:
    """A computation delay in samples: 0 or 1.

    Parameters
    ----------
    delay : int
        Samples between the measurement and the output computed from it being applied.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        For anything but 0 or 1.
    """
    if delay not in (0, 1) or isinstance(delay, bool):
        raise ValueError(f"delay must be 0 or 1 samples, got {delay!r}")
    return int(delay)


def derivative_pole(filter_time: float, sample_time: float) -> float:
    """Pole a = T_f / (T_f + T_s) of the first-order filter on the derivative (0 = none).

    Parameters
    ----------
    filter_time : float
        Filter time constant T_f [s] (0: no filter).
    sample_time : float
        Sample time T_s [s].

    Returns
    -------
    float
        The pole a, in [0, 1).
    """
    return filter_time / (filter_time + sample_time)


class PID:
    """Discrete incremental PID of Eq. 19 with output saturation, anti-windup and a filtered
    derivative.

    Parameters
    ----------
    kp, ki, kd : float
        Per-sample gains of the incremental form (>= 0).
    sample_time : float
        Sample time T_s [s] (> 0).
    output_limit : float
        Symmetric output saturation [V] (> 0).
    derivative_filter : float
        First-order filter time constant T_f on the derivative [s] (0 = none).
    delay : int
        Computation delay [samples], 0 or 1: with 1 the output computed at sample k is
        applied at k + 1.
    """

    def __init__(
        self,
        kp: float,
        ki: float,
        kd: float,
        sample_time: float,
        output_limit: float = 24.0,
        derivative_filter: float = 0.0,
        delay: int = 0,
    ) -> None:
        for name, v in (
            ("kp", kp),
            ("ki", ki),
            ("kd", kd),
            ("derivative_filter", derivative_filter),
        ):
            if not (v >= 0.0 and math.isfinite(v)):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if not (sample_time > 0.0 and math.isfinite(sample_time)):
            raise ValueError(f"sample_time must be > 0, got {sample_time!r}")
        if not output_limit > 0.0:
            raise ValueError(f"output_limit must be > 0, got {output_limit!r}")
        self.delay = check_delay(delay)
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.sample_time = float(sample_time)
        self.output_limit = float(output_limit)
        self.derivative_filter = float(derivative_filter)
        self.reset()

    @classmethod
    def from_settings(cls, c: Any) -> PID:
        """Build from a :class:`hydrocli.manifest.ControllerConfig` (or anything with its fields).

        Parameters
        ----------
        c : hydrocli.manifest.ControllerConfig
            Gains (per sample), sample time [s], output limit [V], derivative filter [s].

        Returns
        -------
        PID
        """
        return cls(
            c.kp,
            c.ki,
            c.kd,
            c.sample_time,
            c.output_limit,
            c.derivative_filter,
            getattr(c, "delay", 0),
        )

    @property
    def alpha(self) -> float:
        """Derivative filter pole a = T_f / (T_f + T_s)."""
        return derivative_pole(self.derivative_filter, self.sample_time)

    @property
    def gains(self) -> tuple[float, float, float]:
        """The per-sample gains (kp, ki, kd)."""
        return (self.kp, self.ki, self.kd)

    def continuous_gains(self) -> tuple[float, float, float]:
        """Equivalent continuous (Kp, Ki/T_s [1/s], Kd T_s [s])."""
        return (self.kp, self.ki / self.sample_time, self.kd * self.sample_time)

    def reset(self) -> None:
        """Forget the signal history (v(k-1) = e(k-1) = d(k-1) = 0)."""
        self._u = 0.0
        self._e1 = 0.0
        self._d1 = 0.0
        self._held = 0.0  # computed output waiting for the next sample (delay=1)

    def update(self, r: float, y: float) -> float:
        """One sample: reference and measurement [V] -> controller output [V].

        A non-finite input gives 0 V (the safe output) and leaves the history as it was, so
        one NaN reading cannot poison the integrator (NaN would pass any clamp).

        Parameters
        ----------
        r : float
            Reference [V].
        y : float
            Measured output [V].

        Returns
        -------
        float
            Controller output [V], clamped to ``+-output_limit``.
        """
        e = r - y
        if not math.isfinite(e):
            return 0.0
        a = self.alpha
        d = a * self._d1 + (1.0 - a) * (e - self._e1)
        v = self._u + self.kp * (e - self._e1) + self.kd * (d - self._d1)
        vi = v + self.ki * e
        lim = self.output_limit
        if not ((vi > lim and e > 0.0) or (vi < -lim and e < 0.0)):
            v = vi  # integrate unless that pushes a saturated output further out
        self._u, self._e1, self._d1 = v, e, d
        u = lim if v > lim else (-lim if v < -lim else v)
        if self.delay:
            u, self._held = self._held, u
        return u

    def state(self) -> tuple[float, float, float]:
        """The signal history (v(k-1), e(k-1), d(k-1)), to restore with :meth:`set_state`.

        Returns
        -------
        tuple of float
            Unsaturated output [V], error [V], filtered derivative [V].
        """
        return (self._u, self._e1, self._d1)

    def set_state(self, state: tuple[float, float, float]) -> None:
        """Restore a signal history saved by :meth:`state`.

        Parameters
        ----------
        state : tuple of float
            (v(k-1), e(k-1), d(k-1)) [V].
        """
        self._u, self._e1, self._d1 = (float(s) for s in state)

    def tf_discrete(self) -> control.TransferFunction:
        """Linear (unsaturated) controller as a discrete transfer function.

        C(z) = Kp + Ki / (1 - z^-1) + Kd (1 - a)(1 - z^-1) / (1 - a z^-1), times z^-1 with a
        computation delay; the incremental form is the difference of this positional PID.
        """
        a, ts = self.alpha, self.sample_time
        z = control.tf([1.0, 0.0], [1.0], ts)
        one = control.tf([1.0], [1.0], ts)
        c = self.kp * one + self.ki * z / (z - 1.0)
        if self.kd:
            c = c + self.kd * (1.0 - a) * (z - 1.0) / (z - a)
        c = control.minreal(c, verbose=False) if self.kd else c
        return c * control.tf([1.0], [1.0, 0.0], ts) if self.delay else c

    def as_dict(self) -> dict[str, Any]:
        """The settings as a JSON-able dict (``type: pid``, gains, times in s, limit in V).

        Returns
        -------
        dict
        """
        return {
            "type": "pid",
            "kp": self.kp,
            "ki": self.ki,
            "kd": self.kd,
            "sample_time": self.sample_time,
            "output_limit": self.output_limit,
            "derivative_filter": self.derivative_filter,
            "delay": self.delay,
        }

    def __repr__(self) -> str:
        extra = f", delay={self.delay}" if self.delay else ""
        return (
            f"PID(kp={self.kp:.6g}, ki={self.ki:.6g}, kd={self.kd:.6g}, "
            f"sample_time={self.sample_time:g}{extra})"
        )


# --------------------------------------------------------------------------- plants
def discretise_plant(model: Any, sample_time: float) -> tuple[Any, ...]:
    """ZOH (A, B, C, D) arrays of a LinearModel / TransferFunction / StateSpace at T_s.

    A tuple ``(A, B, C, D)`` is taken as already discretised at T_s and passed through (so
    callers that simulate one plant many times discretise it once).

    Parameters
    ----------
    model : hydrocli.plant.linear.LinearModel or control.TransferFunction or control.StateSpace
        Continuous plant, controller output [V] -> sensor voltage [V]; a ZOH-sampled
        ``(A, B, C, D)`` tuple (from :func:`discretise_plant`) is used as is.
    sample_time : float
        T_s [s].

    Returns
    -------
    tuple
        ``(A, B, C, D)``: (n, n), (n,), (n,) arrays and a float.
    """
    if isinstance(model, tuple):
        return model
    if isinstance(model, LinearModel):
        return _zoh_arrays(*model.num_den(), sample_time)
    sys = model
    d = zoh(sys, sample_time)
    A, B, C, D = (np.ascontiguousarray(np.asarray(m, dtype=float)) for m in (d.A, d.B, d.C, d.D))
    return A, B[:, 0].copy(), C[0].copy(), float(D[0, 0])


def _zoh_arrays(num: np.ndarray, den: np.ndarray, sample_time: float) -> tuple[Any, ...]:
    """ZOH ``(A, B, C, D)`` of ``num/den`` straight from scipy: the realisation and the matrix
    exponential python-control's ``c2d(ss(tf(num, den)))`` computes (the same numbers, tested),
    without its system objects (~4x faster: the Monte Carlo discretises a plant per draw)."""

    A, B, C, D = signal.tf2ss(num, den)
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, C, D), sample_time, method="zoh")
    A_, B_, C_ = (np.ascontiguousarray(np.asarray(m, dtype=float)) for m in (Ad, Bd, Cd))
    return A_, B_[:, 0].copy(), C_[0].copy(), float(Dd[0, 0])


def discretise_models(models: Sequence[LinearModel], sample_time: float) -> list[tuple]:
    """:func:`discretise_plant` of many structured models at once (Monte Carlo draws).

    The realisation and the matrix exponentials of :func:`_zoh_arrays` (scipy's ``tf2ss``
    and ``cont2discrete``), their elementwise steps broadcast over the models of one order
    and the exponentials in one stacked :func:`scipy.linalg.expm` (which works slice by
    slice): the same numbers (tested), without the per-model Python.  A model whose
    normalised numerator has a leading coefficient scipy would trim (``|b0| <= 1e-14``) is
    discretised on its own.

    Parameters
    ----------
    models : sequence of hydrocli.plant.linear.LinearModel
        Continuous plants.
    sample_time : float
        T_s [s].

    Returns
    -------
    list of tuple
        ``(A, B, C, D)`` per model, as :func:`discretise_plant`.
    """

    pairs = [m.num_den() for m in models]
    out: list[tuple | None] = [None] * len(pairs)
    for order in {den.size for _, den in pairs}:
        idx = [i for i, (num, den) in enumerate(pairs) if den.size == order]
        num = np.array([pairs[i][0] for i in idx])
        den = np.array([pairs[i][1] for i in idx])
        lead = den[:, 0] != 0.0  # else scipy trims the denominator
        num, den = num / den[:, :1], den / den[:, :1]  # scipy's normalize
        ok = lead & (np.abs(num[:, 0]) > 1e-14) & np.all(np.isfinite(den), axis=1)
        for i in (i for i, good in zip(idx, ok, strict=True) if not good):
            out[i] = discretise_plant(models[i], sample_time)
        idx = [i for i, good in zip(idx, ok, strict=True) if good]
        if not idx:
            continue
        num, den = num[ok], den[ok]
        rows, n = len(idx), order - 1
        num = np.hstack((np.zeros((rows, order - num.shape[1])), num))  # tf2ss
        em = np.zeros((rows, n + 1, n + 1))
        em[:, 0, :n] = -den[:, 1:]
        em[:, 1:n, :n] = np.eye(n - 1, n)
        em[:, :n, n] = np.eye(n, 1)[:, 0]
        C = num[:, 1:] - num[:, :1] * den[:, 1:]
        ms = linalg.expm(sample_time * em)  # cont2discrete, zoh
        for k, i in enumerate(idx):
            A_, B_ = np.ascontiguousarray(ms[k, :n, :n]), ms[k, :n, n].copy()
            out[i] = (A_, B_, np.ascontiguousarray(C[k]), float(num[k, 0]))
    return [p for p in out if p is not None]


def _observability(A: np.ndarray, C: np.ndarray) -> np.ndarray:
    rows = [C]
    for _ in range(A.shape[0] - 1):
        rows.append(rows[-1] @ A)
    return np.vstack(rows)


def map_state(x: np.ndarray, old: tuple, new: tuple) -> np.ndarray:
    """State of the ``new`` realisation whose free response matches ``old``'s from state x.

    Used when the plant changes part-way: the two transfer functions' state-space realisations
    do not share coordinates, so we keep the output and its free-response continuation.

    Parameters
    ----------
    x : numpy.ndarray
        State of the ``old`` realisation.
    old, new : tuple
        ZOH-sampled ``(A, B, C, D)`` of the plant before and after the change.

    Returns
    -------
    numpy.ndarray
        State of ``new`` (least-squares match of the free responses).
    """
    O1 = _observability(old[0], old[2])
    O2 = _observability(new[0], new[2])
    n = min(O1.shape[0], O2.shape[0])
    return np.linalg.lstsq(O2[:n], O1[:n] @ x, rcond=None)[0]
