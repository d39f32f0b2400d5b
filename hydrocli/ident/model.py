"""Model structures to identify and their fast zero-order-hold simulation.

Two structures share one interface (``names``, ``theta0``, ``num_den(theta)``):

* :class:`Structured` -- the paper's Eq. 13: a :class:`~hydrocli.plant.linear.LinearModel`
  with a few free physical parameters and the rest fixed at their nominal values;
* :class:`PlainTF` -- an unstructured transfer function of given orders (for comparison).

The output-error fit simulates the model hundreds of times, so :func:`zoh_coefficients` computes the
exact ZOH equivalent with one small matrix exponential and the simulation is a
``scipy.signal.lfilter`` call.  The initial condition is handled by :func:`respond` under one
of three conventions (zero state, state estimated by least squares, or state carried over from
earlier data by simulating from the start of the record).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal as sps

from hydrocli.plant.linear import LinearModel
from hydrocli.plant.params import GAIN_PARAMETERS

__all__ = ["Structured", "PlainTF", "zoh_coefficients", "free_basis", "respond", "simulate"]

#: Initial-condition conventions understood by :func:`respond`.
CONVENTIONS = ("zero", "carried", "estimated")


# --------------------------------------------------------------------------- structures
@dataclass(frozen=True)
class Structured:
    """Eq. 13 with the parameters ``free`` identified and the others held at ``nominal``.

    ``tau_v > 0`` [s] appends the servo valve's known first-order lag ``1/(tau_v s + 1)`` (Eq. 9
    treats the valve as a pure gain; a bench whose spool lag is not negligible at the data's
    sample rate is better described with it).  At most one gain-only parameter can be free.
    """

    nominal: LinearModel
    free: tuple[str, ...]
    tau_v: float = 0.0

    def __post_init__(self) -> None:
        fields = LinearModel.__dataclass_fields__
        unknown = [n for n in self.free if n not in fields]
        if unknown:
            raise ValueError(f"unknown model parameter(s) {unknown}; known: {list(fields)}")
        gains = [n for n in self.free if n in GAIN_PARAMETERS]
        if len(gains) > 1:
            raise ValueError(
                f"{' and '.join(gains)} enter G(s) only through the gain "
                "K_a K_sv K_q A_p K_fF / K_ce: at most one of them can be identified"
            )

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the identified parameters (``free``)."""
        return self.free

    @property
    def theta0(self) -> np.ndarray:
        """Start values: the nominal values of the free parameters (SI)."""
        return np.array([getattr(self.nominal, n) for n in self.free], dtype=float)

    def model(self, theta: np.ndarray) -> LinearModel:
        """The linear model with the free parameters set to ``theta`` (SI, :attr:`names` order)."""
        return self.nominal.with_(**{n: float(v) for n, v in zip(self.free, theta, strict=True)})

    def num_den(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator (V -> V, highest power of s first) at ``theta``, valve lag
        included."""
        num, den = self.model(theta).num_den()
        return num, self.valve_factor(den)

    def valve_factor(self, den: np.ndarray) -> np.ndarray:
        """``den`` times the valve lag (unchanged for a pure-gain valve)."""
        return np.polymul(den, [self.tau_v, 1.0]) if self.tau_v > 0 else den


@dataclass(frozen=True)
class PlainTF:
    """``(b_m s^m + ... + b_0) / (a_n s^n + ... + a_1 s + 1)``; theta = [b_m..b_0, a_n..a_1]."""

    nb: int
    na: int

    def __post_init__(self) -> None:
        if self.na < 1 or not 0 <= self.nb <= self.na:
            raise ValueError(
                f"need 0 <= numerator order ({self.nb}) <= denominator order ({self.na}) >= 1"
            )

    @property
    def names(self) -> tuple[str, ...]:
        """Coefficient names ``b_m .. b_0, a_n .. a_1``."""
        b = tuple(f"b{k}" for k in range(self.nb, -1, -1))
        a = tuple(f"a{k}" for k in range(self.na, 0, -1))
        return b + a

    def num_den(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator (highest power of s first; ``den`` ends in 1) of ``theta``."""
        theta = np.asarray(theta, dtype=float)
        return theta[: self.nb + 1].copy(), np.append(theta[self.nb + 1 :], 1.0)

    def theta_of(self, num: np.ndarray, den: np.ndarray) -> np.ndarray:
        """Parameter vector of a TF, normalised so the constant term of ``den`` is 1 (leading
        coefficients 0 where the TF's orders are lower)."""
        num = np.trim_zeros(np.atleast_1d(np.asarray(num, dtype=float)), "f")
        den = np.trim_zeros(np.atleast_1d(np.asarray(den, dtype=float)), "f")
        if num.size > self.nb + 1 or den.size > self.na + 1:
            raise ValueError(
                f"a TF of orders {num.size - 1}/{den.size - 1} does not fit PlainTF"
                f"({self.nb}, {self.na})"
            )
        num, den = num / den[-1], den / den[-1]
        # lower orders than the structure's: the missing leading coefficients are 0
        num = np.concatenate([np.zeros(self.nb + 1 - num.size), num])
        den = np.concatenate([np.zeros(self.na + 1 - den.size), den])
        return np.concatenate([num, den[:-1]])


# --------------------------------------------------------------------------- simulation
def zoh_coefficients(num: np.ndarray, den: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold equivalent of a proper continuous TF (highest power first).

    Returns the discrete ``(b, a)`` in powers of ``z^-1`` with ``a[0] = 1``, ready for
    ``scipy.signal.lfilter``.  Built from the controllable canonical form, one block matrix
    exponential ``expm([[A, B], [0, 0]] dt)`` and ``num = poly(A_d - B_d C) - poly(A_d) +
    D poly(A_d)`` -- about 20x faster than ``scipy.signal.cont2discrete``.
    """
    den = np.trim_zeros(np.atleast_1d(np.asarray(den, dtype=float)), "f")
    num = np.trim_zeros(np.atleast_1d(np.asarray(num, dtype=float)), "f")
    n = den.size - 1
    if num.size > den.size:
        raise ValueError("improper transfer function (numerator order > denominator order)")
    num, den = num / den[0], den / den[0]
    num = np.concatenate([np.zeros(n + 1 - num.size), num])
    D = num[0]
    if n == 0:
        return np.array([D]), np.array([1.0])
    c = num[1:] - D * den[1:]  # strictly proper part in the controllable canonical form
    M = np.zeros((n + 1, n + 1))
    M[0, :n] = -den[1:]
    M[1:n, : n - 1] = np.eye(n - 1)
    M[0, n] = 1.0
    with np.errstate(all="ignore"):
        E = _expm(M * dt)
    if not np.all(np.isfinite(E)):  # a pole so far in the right half-plane the ZOH overflows
        return np.full(n + 1, np.nan), np.full(n + 1, np.nan)
    Ad, Bd = E[:n, :n], E[:n, n]
    a = np.poly(Ad).real
    b = np.poly(Ad - np.outer(Bd, c)).real - a + D * a
    return b, a


def _expm(M: np.ndarray) -> np.ndarray:
    """Matrix exponential of a small matrix: Taylor series (order 14) with scaling and squaring.

    Uses only matrix products: ``scipy.linalg.expm`` calls LAPACK, whose thread start-up
    dominates for a 4x4 matrix on a busy machine (100x slower), and the fit calls this ~1000
    times.  The scaled matrix has 1-norm <= 0.5, where the truncation error is < 1e-17.
    """
    norm = float(np.abs(M).sum(axis=0).max())
    s = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    A = M / 2.0**s
    E = np.eye(M.shape[0]) + A
    term = A
    for k in range(2, 15):
        term = term @ A / k
        E = E + term
    for _ in range(s):
        E = E @ E
    return E


def free_basis(b: np.ndarray, a: np.ndarray, n_samples: int) -> np.ndarray:
    """Free responses ``(n_samples, order)`` of the discrete system, one per initial state."""
    n = max(a.size, b.size) - 1
    basis = np.empty((n_samples, n))
    zeros = np.zeros(n_samples)
    for i in range(n):
        zi = np.zeros(n)
        zi[i] = 1.0
        basis[:, i] = sps.lfilter(b, a, zeros, zi=zi)[0]
    return basis


def respond(
    b: np.ndarray,
    a: np.ndarray,
    u: np.ndarray,
    y: np.ndarray | None = None,
    convention: str = "zero",
    start: int = 0,
) -> np.ndarray:
    """Simulated output on the window of a discrete model under an initial-condition convention.

    ``zero``: the model starts at rest at the window's first sample (``u`` is the window's);
    ``carried``: it starts at rest at the record's first sample and its state is carried into
    the window (``u`` runs from the record start, ``start`` is the window's first sample);
    ``estimated``: the initial state is the least-squares fit to the measured ``y`` on the window.
    """
    if convention == "carried":
        return sps.lfilter(b, a, u)[start:]
    yz = sps.lfilter(b, a, u[start:])
    if convention == "zero":
        return yz
    if convention == "estimated":
        if y is None:
            raise ValueError("the 'estimated' convention needs the measured output")
        basis = free_basis(b, a, yz.size)
        if not (np.all(np.isfinite(basis)) and np.all(np.isfinite(yz))):
            return np.full(yz.size, np.nan)  # an unstable model overflowed
        x0, *_ = np.linalg.lstsq(basis, y - yz, rcond=None)
        return yz + basis @ x0
    raise ValueError(f"unknown initial-condition convention {convention!r}; use {CONVENTIONS}")


def simulate(num: np.ndarray, den: np.ndarray, u: np.ndarray, dt: float, **kwargs) -> np.ndarray:
    """ZOH simulation of a continuous TF: :func:`zoh_coefficients`, then :func:`respond` with
    ``kwargs`` (``y``, ``convention``, ``start``)."""
    b, a = zoh_coefficients(num, den, dt)
    return respond(b, a, np.asarray(u, dtype=float), **kwargs)
