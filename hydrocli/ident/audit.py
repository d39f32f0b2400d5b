"""Audit of an identified model: frequency responses, the band a record supports, an empirical
(Welch) estimate from the data, the model's confidence band over its covariance, and its errors
against a reference (the simulator's linearisation, or the estimate)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal as sps

from hydrocli.ident.estimate import Estimate

__all__ = [
    "Band",
    "EmpiricalTF",
    "frequency_grid",
    "response",
    "ss_response",
    "coherent_range",
    "valid_band",
    "empirical_tf",
    "confidence_band",
    "compare",
    "magnitude_db",
    "phase_deg",
]


@dataclass(frozen=True)
class Band:
    """A frequency band [rad/s] and what sets each edge (e.g. ``"Nyquist frequency"``)."""

    low: float
    high: float
    low_reason: str
    high_reason: str

    def as_dict(self) -> dict:
        """JSON-able form: ``low``, ``high`` [rad/s] and the reasons."""
        return {
            "low": float(self.low),
            "high": float(self.high),
            "low_reason": self.low_reason,
            "high_reason": self.high_reason,
        }


@dataclass(frozen=True)
class EmpiricalTF:
    """A non-parametric frequency-response estimate: ``H`` at ``omega`` [rad/s] (DC excluded),
    the magnitude-squared ``coherence`` (0..1) of its input and output, and ``method`` in a line."""

    omega: np.ndarray
    H: np.ndarray
    coherence: np.ndarray
    method: str


def frequency_grid(low: float, high: float, n: int = 200) -> np.ndarray:
    """``n`` log-spaced frequencies from ``low`` to ``high`` [rad/s]."""
    return np.logspace(np.log10(low), np.log10(high), n)


def response(num: np.ndarray, den: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Complex frequency response ``G(j omega)`` of a continuous TF (highest power of s first)."""
    s = 1j * np.asarray(omega, dtype=float)
    return np.polyval(np.asarray(num, float), s) / np.polyval(np.asarray(den, float), s)


def ss_response(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, omega: np.ndarray
) -> np.ndarray:
    """Frequency response ``C (j omega I - A)^-1 B + D`` of a continuous SISO state-space model."""
    A, B, C = (np.asarray(m, dtype=float) for m in (A, B, C))
    d = float(np.asarray(D, dtype=float).ravel()[0]) if np.size(D) else 0.0
    eye = np.eye(A.shape[0])
    b = B.reshape(-1)
    c = C.reshape(-1)
    return np.array([c @ np.linalg.solve(1j * w * eye - A, b) + d for w in omega])


def magnitude_db(H: np.ndarray) -> np.ndarray:
    """``20 log10 |H|`` [dB]."""
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.abs(H))


def phase_deg(H: np.ndarray) -> np.ndarray:
    """Phase [deg], unwrapped along the frequency axis."""
    return np.degrees(np.unwrap(np.angle(H)))


def coherent_range(
    omega: np.ndarray, coherence: np.ndarray, level: float
) -> tuple[float, float] | None:
    """The band where the data are coherent [rad/s], or None if nowhere.

    The first run of frequencies (from the lowest one whose coherence reaches ``level``)
    with coherence at or above ``level``, a single bin below it tolerated (a Welch estimate of
    few segments scatters).  When the lowest estimated frequency is already coherent the low
    edge is 0: below the estimate's resolution the coherence is unknown, not absent (the
    estimation window bounds the band there).
    """
    ok = np.asarray(coherence, float) >= level
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return None
    top = idx[0]
    for k in idx[1:]:
        if k - top > 2:  # two or more bins in a row below the level end the band
            break
        top = k
    return (float(omega[idx[0]]) if idx[0] > 0 else 0.0), float(omega[top])


def valid_band(
    window: float,
    dt: float,
    excitation_high: float | None = None,
    coherent: tuple[float, float] | None = None,
    level: float | None = None,
) -> Band:
    """The band an identification record supports: the highest of the lower edges and the
    lowest of the upper ones.

    Below ``2 pi / window`` (the estimation window [s]) it holds less than one period, so a
    model's response there is extrapolated; above Nyquist ``pi / dt`` nothing is in the data;
    above the excitation's -3 dB edge ``excitation_high`` [rad/s] the input carries little power;
    outside the ``coherent`` band (:func:`coherent_range` at ``level``; ``(0, 0)``: nowhere)
    the data carry no signal the model could be judged by.
    """
    lows = {"estimation window": 2.0 * np.pi / window}
    edges = {"Nyquist frequency": np.pi / dt}
    if excitation_high is not None:
        edges["excitation band edge"] = float(excitation_high)
    if coherent is not None:
        what = f"coherence of the data >= {level:g}" if level else "coherence"
        lows[what], edges[what] = float(coherent[0]), float(coherent[1])
    low = max(lows, key=lambda k: lows[k])
    high = min(edges, key=lambda k: edges[k])
    return Band(float(lows[low]), float(edges[high]), low, high)


def empirical_tf(
    u: np.ndarray,
    y: np.ndarray,
    dt: float,
    command: np.ndarray | None = None,
    segments: int = 8,
) -> EmpiricalTF:
    """Welch estimate (about ``segments`` Hann segments, 50 % overlap) of ``u -> y``.

    With the closed loop's ``command``, ``H = S_ry / S_ru`` (indirect: consistent under
    feedback because the command is uncorrelated with the noise) and the coherence is that of
    ``r -> y``; without it ``H = S_uy / S_uu`` (H1).
    """
    u, y = np.asarray(u, float), np.asarray(y, float)
    nper = int(2 ** np.floor(np.log2(max(16, u.size // max(1, segments)))))
    nper = min(nper, u.size)
    fs = 1.0 / dt
    kw = dict(fs=fs, nperseg=nper, detrend="constant")
    x = u if command is None else np.asarray(command, float)
    f, s_xy = sps.csd(x, y, **kw)
    _, s_xu = sps.welch(u, **kw) if command is None else sps.csd(x, u, **kw)
    _, coh = sps.coherence(x, y, **kw)
    with np.errstate(divide="ignore", invalid="ignore"):
        H = s_xy / s_xu
    if command is None:
        method = f"S_uy / S_uu (H1), Welch, {nper} samples"
    else:
        method = f"S_ry / S_ru (command -> force over command -> input), Welch, {nper} samples"
    keep = f > 0
    return EmpiricalTF(2.0 * np.pi * f[keep], H[keep], coh[keep], method)


def confidence_band(
    structure: object,
    estimate: Estimate,
    omega: np.ndarray,
    rng: np.random.Generator,
    draws: int = 200,
    level: float = 0.95,
) -> dict[str, np.ndarray] | None:
    """Pointwise ``level`` band of the model's Bode plot over parameter draws from the covariance:
    ``magnitude_low/high`` [dB], ``phase_low/high`` [deg]; None when the covariance is not
    finite (parameters not identifiable).

    Parameters are drawn log-normally, ``theta exp(q)`` with ``q ~ N(0, cov / theta theta^T)``
    (the output-error fit's log parametrisation, where its covariance is linearised).
    """
    theta = np.asarray(estimate.values, float)
    cov = np.asarray(estimate.cov, float)
    if not (np.all(np.isfinite(cov)) and np.all(theta > 0)):
        return None
    cov_q = cov / np.outer(theta, theta)
    q = rng.multivariate_normal(np.zeros(theta.size), cov_q, size=draws, method="eigh")
    mags, phases = [], []
    for row in q:
        num, den = structure.num_den(theta * np.exp(row))  # type: ignore[attr-defined]
        H = response(num, den, omega)
        mags.append(magnitude_db(H))
        phases.append(phase_deg(H))
    a = 50.0 * (1.0 - level)
    m, p = np.array(mags), np.array(phases)
    return {
        "magnitude_low": np.percentile(m, a, axis=0),
        "magnitude_high": np.percentile(m, 100.0 - a, axis=0),
        "phase_low": np.percentile(p, a, axis=0),
        "phase_high": np.percentile(p, 100.0 - a, axis=0),
    }


def compare(model: np.ndarray, reference: np.ndarray) -> dict[str, float]:
    """Magnitude [dB] and phase [deg] errors of a model's response against a reference on the
    same frequencies (the phase difference wrapped to +-180 deg)."""
    dm = magnitude_db(model) - magnitude_db(reference)
    dp = np.degrees(np.angle(model / reference))
    return {
        "max_magnitude_error_db": float(np.max(np.abs(dm))),
        "rms_magnitude_error_db": float(np.sqrt(np.mean(dm**2))),
        "max_phase_error_deg": float(np.max(np.abs(dp))),
    }
