"""Excitation signals for identification experiments, evaluated on a given time axis.

Every generator takes the sample instants ``t`` [s] and returns one value per instant, held
until the next instant (the sampled-data convention of the plant simulator).  Levels are in
whatever unit the caller works in (N for a force command, V for a valve command): each signal
spans ``[low, high]``.  Random signals draw only from the ``rng`` they are given, so a seeded
generator makes them reproducible.
"""

from __future__ import annotations

import numpy as np
from scipy import signal as sps

__all__ = ["random_steps", "prbs", "gbn", "chirp", "multisine", "hold_mean", "quantise"]


def _check_levels(low: float, high: float) -> None:
    if not high > low:
        raise ValueError(f"high ({high}) must be greater than low ({low})")


def random_steps(
    t: np.ndarray,
    n_steps: int,
    duration: float,
    low: float,
    high: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Piecewise-constant levels drawn uniformly in ``[low, high]`` (the paper's "random" source),
    one per sample instant ``t`` [s].

    Level ``j`` of ``n_steps`` holds on ``[j duration/n_steps, (j+1) duration/n_steps)`` (the
    paper: 1002 in 10 s).
    """
    _check_levels(low, high)
    if n_steps < 1:
        raise ValueError(f"n_steps must be >= 1, got {n_steps}")
    levels = rng.uniform(low, high, n_steps)
    # a tiny relative guard so an instant exactly on a switching time gets the new level
    idx = np.floor(np.asarray(t) * n_steps / duration + 1e-9).astype(int)
    return levels[np.clip(idx, 0, n_steps - 1)]


def prbs(t: np.ndarray, hold: float, low: float, high: float, nbits: int = 10) -> np.ndarray:
    """Maximum-length pseudo-random binary sequence of ``low``/``high``, one bit per ``hold`` [s].

    Deterministic (``scipy.signal.max_len_seq`` from the all-ones state); the sequence repeats
    after ``2**nbits - 1`` bits.  Its spectrum is flat up to about ``0.44 / hold`` Hz.
    """
    _check_levels(low, high)
    if hold <= 0:
        raise ValueError(f"hold must be positive, got {hold}")
    seq = sps.max_len_seq(nbits)[0].astype(float)
    idx = np.floor(np.asarray(t) / hold + 1e-9).astype(int) % seq.size
    return low + (high - low) * seq[idx]


def gbn(
    t: np.ndarray,
    hold: float,
    p_switch: float,
    low: float,
    high: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Generalised binary noise of ``low``/``high``: at each ``hold`` [s] tick the level switches
    with probability ``p_switch`` in (0, 1].

    Small ``p_switch`` puts more power at low frequencies (mean dwell ``hold / p_switch``),
    which suits slow plants better than a PRBS of the same clock.
    """
    _check_levels(low, high)
    if hold <= 0:
        raise ValueError(f"hold must be positive, got {hold}")
    if not 0.0 < p_switch <= 1.0:
        raise ValueError(f"p_switch must be in (0, 1], got {p_switch}")
    idx = np.floor(np.asarray(t) / hold + 1e-9).astype(int)
    n_ticks = int(idx.max()) + 1 if idx.size else 0
    flips = rng.random(n_ticks) < p_switch
    flips[0] = False
    state = np.cumsum(flips) % 2
    return np.where(state[idx] == 1, high, low).astype(float)


def chirp(
    t: np.ndarray,
    f0: float,
    f1: float,
    duration: float,
    low: float,
    high: float,
    method: str = "logarithmic",
) -> np.ndarray:
    """Swept sine (``linear`` or ``logarithmic``) from ``f0`` to ``f1`` Hz over ``duration`` [s],
    spanning ``[low, high]``."""
    _check_levels(low, high)
    s = sps.chirp(np.asarray(t, dtype=float), f0=f0, t1=duration, f1=f1, method=method, phi=-90)
    return 0.5 * (low + high) + 0.5 * (high - low) * s


def multisine(
    t: np.ndarray,
    f_min: float,
    f_max: float,
    duration: float,
    low: float,
    high: float,
    n_lines: int | None = None,
    phases: str = "schroeder",
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Sum of sines on harmonics of ``1/duration`` in ``[f_min, f_max]`` Hz, min-max scaled to
    exactly ``[low, high]`` over the given instants.

    ``n_lines`` harmonics spread evenly over the band (default: every harmonic in it).
    Schroeder phases give a low crest factor deterministically; random phases need ``rng``.
    """
    _check_levels(low, high)
    f0 = 1.0 / duration
    k = np.arange(max(1, int(np.ceil(f_min / f0))), int(np.floor(f_max / f0)) + 1)
    if k.size == 0:
        raise ValueError(f"no harmonic of 1/duration = {f0:g} Hz in [{f_min}, {f_max}] Hz")
    if n_lines is not None and n_lines < k.size:
        k = k[np.unique(np.round(np.linspace(0, k.size - 1, n_lines)).astype(int))]
    if phases == "schroeder":
        m = np.arange(1, k.size + 1)
        phi = -np.pi * m * (m - 1) / k.size
    elif phases == "random":
        if rng is None:
            raise ValueError("random phases need an rng")
        phi = rng.uniform(-np.pi, np.pi, k.size)
    else:
        raise ValueError(f"phases must be 'schroeder' or 'random', got {phases!r}")
    tt = np.asarray(t, dtype=float)
    s = np.cos(2 * np.pi * f0 * np.outer(tt, k) + phi).sum(axis=1)
    span = s.max() - s.min()
    s = (s - s.min()) / span if span > 0 else np.zeros_like(s)
    return low + (high - low) * s


def hold_mean(x: np.ndarray, factor: int) -> np.ndarray:
    """Means of consecutive blocks of ``factor`` samples (last axis; an incomplete last block is
    dropped).

    The mean of a held command over a recording interval is its zero-order-hold equivalent for
    the integrating part of a plant: the integral over the interval is preserved.
    """
    x = np.asarray(x, dtype=float)
    n = x.shape[-1] // factor
    return x[..., : n * factor].reshape(*x.shape[:-1], n, factor).mean(axis=-1)


def quantise(x: np.ndarray, bits: int, lo: float, hi: float) -> np.ndarray:
    """Mid-tread ADC quantisation to ``bits`` over ``[lo, hi]`` (unit of ``x``), clipped there."""
    if bits < 1:
        raise ValueError(f"bits must be >= 1, got {bits}")
    q = (hi - lo) / (2**bits - 1)
    return lo + np.round((np.clip(x, lo, hi) - lo) / q) * q
