"""Goodness of fit and residual analysis.

``fit %`` is MATLAB ``compare``'s normalised root-mean-square measure,
``100 (1 - ||y - y_hat|| / ||y - mean(y)||)``: 100 % is a perfect fit, 0 % is no better than
the mean, and it is unbounded below.  It depends on how the model's initial state is chosen
(see :func:`hydrocli.ident.model.respond`); always report the convention with the number.
"""

from __future__ import annotations

import numpy as np
from scipy import signal, stats

__all__ = ["fit_percent", "residual_analysis"]


def fit_percent(y: np.ndarray, y_hat: np.ndarray) -> float:
    """``100 (1 - ||y - y_hat|| / ||y - mean(y)||)`` [%]; ``nan`` for a constant ``y``."""
    y, y_hat = np.asarray(y, dtype=float), np.asarray(y_hat, dtype=float)
    if y.shape != y_hat.shape:
        raise ValueError(f"shapes differ: {y.shape} vs {y_hat.shape}")
    spread = np.linalg.norm(y - y.mean())
    if spread == 0.0:
        return float("nan")
    return float(100.0 * (1.0 - np.linalg.norm(y - y_hat) / spread))


def _xcorr(a: np.ndarray, b: np.ndarray, max_lag: int) -> np.ndarray:
    """Normalised cross-correlation ``r_ab(k) = sum a[t+k] b[t] / (N sd_a sd_b)``, k = -M..M."""
    a, b = a - a.mean(), b - b.mean()
    n = a.size
    scale = n * a.std() * b.std()
    # lags -(n-1)..(n-1); by FFT: the direct sum is O(n^2), minutes on a 10^5-sample record
    full = signal.correlate(a, b, mode="full", method="fft")
    mid = n - 1
    r = full[mid - max_lag : mid + max_lag + 1]
    return r / scale if scale > 0 else np.zeros_like(r)


def residual_analysis(
    e: np.ndarray, u: np.ndarray, max_lag: int = 25, confidence: float = 0.99
) -> dict:
    """Whiteness of the residuals and their independence of the input (as MATLAB ``resid``).

    ``lags`` (0..M) and ``autocorr`` with the bound ``z/sqrt(N)``; ``xlags`` (-M..M) and
    ``xcorr`` (input leads residual for positive lags) with the bound
    ``z sqrt(sum_k r_ee(k) r_uu(k)) / sqrt(N)``, which allows for a coloured input (a white
    bound would flag every lag for a slow input); and how many lags lie outside each.
    """
    e, u = np.asarray(e, dtype=float), np.asarray(u, dtype=float)
    n = e.size
    max_lag = int(min(max_lag, n - 1))
    z = stats.norm.ppf(0.5 + confidence / 2.0)
    r_ee = _xcorr(e, e, n - 1)
    r_uu = _xcorr(u, u, n - 1)
    auto = r_ee[n - 1 : n + max_lag]
    cross = _xcorr(e, u, max_lag)
    auto_bound = z / np.sqrt(n)
    # Bartlett's variance of a cross-correlation between independent series; truncated sum
    k = min(n - 1, 4 * max_lag)
    window = slice(n - 1 - k, n + k)
    cross_bound = z * np.sqrt(max(np.sum(r_ee[window] * r_uu[window]), 1e-300)) / np.sqrt(n)
    return {
        "confidence": confidence,
        "lags": np.arange(max_lag + 1),
        "autocorr": auto,
        "autocorr_bound": float(auto_bound),
        "autocorr_outside": int(np.sum(np.abs(auto[1:]) > auto_bound)),
        "xlags": np.arange(-max_lag, max_lag + 1),
        "xcorr": cross,
        "xcorr_bound": float(cross_bound),
        "xcorr_outside": int(np.sum(np.abs(cross) > cross_bound)),
    }
