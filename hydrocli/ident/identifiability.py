"""Which parameters can an experiment estimate?  Local identifiability at nominal.

A ranking by effect (the orthogonal test's range R) says which parameters move a response; it
does not say which can be told apart.  Two parameters whose output sensitivities are
(anti-)parallel act as one: only a combination of them is identifiable (Eq. 12's gain
``K_sv K_q / K_ce`` is one number whichever of the three moves it; above its corner, the slow
pole ``omega_r`` enters only as ``omega_r / K_ce``, so a record shorter than its time constant
cannot separate the two).  For an experiment (its input, sampling and noise): the output
sensitivities ``S_i = dy / d ln theta_i``, their correlation, the Fisher information
``S^T S / sigma^2`` with its Cramer-Rao bounds, and a greedy estimable set (by decreasing
sensitivity, each accepted only if not collinear with one already accepted and every bound
stays below ``max_relative_std``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy import signal

from hydrocli.plant.linear import LinearModel

__all__ = [
    "Identifiability",
    "output_sensitivities",
    "correlation",
    "acting_as_one",
    "analyse",
    "analyse_model",
    "decide",
]

#: |correlation| of two sensitivities above which the parameters act as one.
CORRELATION_LIMIT = 0.99
#: Largest Cramer-Rao relative standard error of an estimable parameter.
MAX_RELATIVE_STD = 0.1


@dataclass(frozen=True)
class Identifiability:
    """What the experiment can estimate (:func:`analyse`); ``sensitivity`` is the RMS of
    ``dy / d ln theta`` over the RMS of ``y``, ``relative_std_bound`` the Cramer-Rao bound with
    every candidate free (None: singular), ``reasons`` why each is or is not estimable,
    ``sigma`` the output noise std [unit of y]."""

    names: list[str]
    sensitivity: dict[str, float]
    correlation: list[list[float]]
    acting_as_one: list[list[str]]
    singular_values: list[float]
    relative_std_bound: dict[str, float | None]
    estimable: list[str]
    reasons: dict[str, str]
    correlation_limit: float
    max_relative_std: float
    sigma: float

    def as_dict(self) -> dict[str, Any]:
        """The analysis as plain JSON-able values."""
        return asdict(self)


def output_sensitivities(
    respond: Callable[[dict[str, float]], np.ndarray],
    nominal: dict[str, float],
    names: Sequence[str],
    step: float = 0.01,
) -> np.ndarray:
    """``dy / d ln theta`` per candidate by central differences of ``respond`` (parameters ->
    output per sample) at ``nominal``, ``(samples, candidates)``."""
    cols = []
    for n in names:
        up = respond({**nominal, n: nominal[n] * float(np.exp(step))})
        down = respond({**nominal, n: nominal[n] * float(np.exp(-step))})
        cols.append((np.asarray(up, float) - np.asarray(down, float)) / (2.0 * step))
    return np.column_stack(cols)


def correlation(S: np.ndarray) -> np.ndarray:
    """Cosine of the angle between every two sensitivity columns (0 for a null column)."""
    norms = np.linalg.norm(S, axis=0)
    safe = np.where(norms > 0, norms, 1.0)
    C = (S.T @ S) / np.outer(safe, safe)
    C[norms == 0, :] = 0.0
    C[:, norms == 0] = 0.0
    return C


def acting_as_one(
    names: Sequence[str], C: np.ndarray, limit: float = CORRELATION_LIMIT
) -> list[list[str]]:
    """Groups of two or more candidates whose sensitivities are (anti-)parallel (|corr| >=
    ``limit``): the connected components of :func:`correlation`, in the order of ``names``."""
    seen: set[int] = set()
    groups = []
    for i in range(len(names)):
        if i in seen:
            continue
        todo, group = [i], {i}
        while todo:
            k = todo.pop()
            for j in range(len(names)):
                if j not in group and abs(C[k, j]) >= limit:
                    group.add(j)
                    todo.append(j)
        seen |= group
        if len(group) > 1:
            groups.append([names[j] for j in sorted(group)])
    return groups


def _crb(S: np.ndarray, sigma: float) -> np.ndarray | None:
    """Cramer-Rao relative std of each column, or None when the information is singular."""
    F = S.T @ S / sigma**2
    try:
        cov = np.linalg.inv(F)
    except np.linalg.LinAlgError:
        return None
    d = np.diag(cov)
    if not np.all(np.isfinite(d)) or np.any(d < 0) or np.linalg.cond(F) > 1e14:
        return None
    return np.sqrt(d)


def analyse(
    names: Sequence[str],
    S: np.ndarray,
    y: np.ndarray,
    sigma: float,
    correlation_limit: float = CORRELATION_LIMIT,
    max_relative_std: float = MAX_RELATIVE_STD,
) -> Identifiability:
    """Sensitivity, correlation, Fisher information and the estimable set of an experiment
    (``S``: output sensitivities to ln(parameter), one column per candidate; ``y``: the nominal
    output; ``sigma``: its noise std, > 0)."""
    names = list(names)
    sigma = float(max(sigma, 1e-12))
    rms_y = float(np.sqrt(np.mean(np.square(y)))) or 1.0
    rel = np.sqrt(np.mean(np.square(S), axis=0)) / rms_y
    C = correlation(S)
    norms = np.linalg.norm(S, axis=0)
    Sn = S / np.where(norms > 0, norms, 1.0)
    sv = np.linalg.svd(Sn, compute_uv=False) if S.size else np.zeros(0)
    full = _crb(S, sigma)
    accepted: list[int] = []
    reasons: dict[str, str] = {}
    for j in sorted(range(len(names)), key=lambda k: (-round(float(rel[k]), 6), k)):
        if norms[j] == 0:
            reasons[names[j]] = "the output does not depend on it"
            continue
        partner = next((k for k in accepted if abs(C[j, k]) >= correlation_limit), None)
        if partner is not None:
            reasons[names[j]] = (
                f"acts as one with {names[partner]} (sensitivity correlation "
                f"{C[j, partner]:+.4f}): only their combination is identifiable"
            )
            continue
        bound = _crb(S[:, [*accepted, j]], sigma)
        if bound is None or bound[-1] > max_relative_std or np.any(bound > max_relative_std):
            worst = "singular" if bound is None else f"{float(np.max(bound)):.3g}"
            reasons[names[j]] = (
                f"freeing it leaves a Cramer-Rao relative std of {worst} (limit "
                f"{max_relative_std:g}): the record does not pin it beside "
                f"{', '.join(names[k] for k in accepted) or 'nothing'}"
            )
            continue
        accepted.append(j)
        reasons[names[j]] = f"estimable: relative std bound {bound[-1]:.3g}"
    return Identifiability(
        names,
        {n: float(v) for n, v in zip(names, rel, strict=True)},
        [[float(c) for c in row] for row in C],
        acting_as_one(names, C, correlation_limit),
        [float(s) for s in sv],
        {n: (None if full is None else float(full[i])) for i, n in enumerate(names)},
        [names[k] for k in sorted(accepted)],
        reasons,
        float(correlation_limit),
        float(max_relative_std),
        sigma,
    )


def analyse_model(
    model: LinearModel,
    names: Sequence[str],
    u: np.ndarray,
    dt: float,
    sigma: float,
    step: float = 0.01,
    **limits: float,
) -> Identifiability:
    """:func:`analyse` of a structured model (input [V] -> output [V]) driven by an experiment's
    input ``u`` [V] held over each sample ``dt`` [s], with output noise std ``sigma`` [V]."""
    base = model.as_dict()
    u = np.asarray(u, dtype=float)

    def respond(p: dict[str, float]) -> np.ndarray:
        # the ZOH-sampled transfer function, filtered in C (exact for a held input)
        num, den = LinearModel(**p).num_den()
        numd, dend, _ = signal.cont2discrete((num, den), dt, method="zoh")
        return signal.lfilter(np.ravel(numd), dend, u)

    S = output_sensitivities(respond, base, names, step)
    return analyse(names, S, respond(base), sigma, **limits)


def decide(analysis: Identifiability, free: Sequence[str]) -> tuple[list[str], list[str]]:
    """The free parameters the experiment can estimate, and a line for each one dropped.

    A free parameter stays when the analysis finds it estimable, or when it stands for a
    group acting as one whose estimable member is not itself free (Eq. 12's gain: any one
    of K_sv, K_q, K_ce sets it).  At least one parameter always stays (the most sensitive).
    """
    stands_for = {}
    for group in analysis.acting_as_one:
        rep = next((n for n in group if n in analysis.estimable), None)
        for n in group:
            stands_for[n] = rep
    kept: list[str] = []
    dropped: list[str] = []
    for n in free:
        rep = stands_for.get(n)
        ok = n in analysis.estimable or (
            rep is not None and rep not in free and not any(stands_for.get(k) == rep for k in kept)
        )
        if n not in analysis.names or ok:
            kept.append(n)
        else:
            dropped.append(f"{n}: {analysis.reasons.get(n, 'not estimable')}")
    if not kept and free:
        best = max(free, key=lambda n: analysis.sensitivity.get(n, 0.0))
        kept, dropped = [best], [d for d in dropped if not d.startswith(f"{best}:")]
    return kept, dropped
