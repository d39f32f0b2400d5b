"""Range analysis (K, k, R) and ANOVA of an orthogonal design.

Notation of the paper's nomenclature: for factor m at level n, K_mn is the sum of the response
over the runs at that level, k_mn its mean, and R_m = max_n k_mn - min_n k_mn the range
("extreme difference"); the larger R_m, the more factor m moves the response.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

__all__ = ["RangeAnalysis", "Anova", "range_analysis", "anova"]


@dataclass(frozen=True)
class RangeAnalysis:
    """Range analysis of one response.

    Attributes
    ----------
    factors : list of str
    K, k : np.ndarray
        (factors x max levels) level sums and level means; NaN where a factor has fewer levels
        or no valid run at that level.
    n : np.ndarray
        Number of valid runs at each level.
    R : np.ndarray
        Range of the level means, per factor.
    best : np.ndarray
        1-based best level per factor (lowest k for ``goal="min"``, highest for ``"max"``).
    ranking : list of str
        Factors by decreasing R (ties keep the factor order).
    """

    factors: list[str]
    K: np.ndarray
    k: np.ndarray
    n: np.ndarray
    R: np.ndarray
    best: np.ndarray
    ranking: list[str]


@dataclass(frozen=True)
class Anova:
    """ANOVA table of one response; pooled factors are part of the error term.

    Attributes
    ----------
    factors : list of str
    SS, dof, MS, F, p, contribution : np.ndarray
        Per factor; F and p are NaN for pooled factors (and when no error term is left).
        ``contribution`` is SS / SS_total in percent.
    pooled : list of str
        Factors pooled into the error term.
    SS_error, dof_error : float, int
        Error term: unassigned columns plus pooled factors.
    SS_total : float
    dof_total : int
    """

    factors: list[str]
    SS: np.ndarray
    dof: np.ndarray
    MS: np.ndarray
    F: np.ndarray
    p: np.ndarray
    contribution: np.ndarray
    pooled: list[str] = field(default_factory=list)
    SS_error: float = 0.0
    dof_error: int = 0
    SS_total: float = 0.0
    dof_total: int = 0


def range_analysis(
    levels: np.ndarray, y: np.ndarray, factors: Sequence[str], goal: str = "min"
) -> RangeAnalysis:
    """K, k and R of each factor for one response ``y``; NaN runs (unstable, not settled) are left
    out of the sums and means.  ``goal`` (``min``/``max``) says which level mean is best.
    """
    levels = np.asarray(levels, dtype=np.int64)
    y = np.asarray(y, dtype=float)
    nlev = int(levels.max()) + 1 if levels.size else 0
    shape = (levels.shape[1], nlev)
    K, k, n = np.full(shape, np.nan), np.full(shape, np.nan), np.zeros(shape, dtype=np.int64)
    ok = np.isfinite(y)
    for j in range(levels.shape[1]):
        for lv in range(int(levels[:, j].max()) + 1):
            sel = (levels[:, j] == lv) & ok
            n[j, lv] = int(sel.sum())
            if n[j, lv]:
                K[j, lv] = float(y[sel].sum())
                k[j, lv] = K[j, lv] / n[j, lv]
    R = np.array([np.ptp(row[np.isfinite(row)]) if np.isfinite(row).any() else np.nan for row in k])
    pick = np.nanargmax if goal == "max" else np.nanargmin
    best = np.array([pick(row) + 1 if np.isfinite(row).any() else 0 for row in k])
    order = sorted(range(len(factors)), key=lambda j: (-R[j] if np.isfinite(R[j]) else np.inf, j))
    return RangeAnalysis(list(factors), K, k, n, R, best, [factors[j] for j in order])


def anova(
    levels: np.ndarray,
    y: np.ndarray,
    factors: Sequence[str],
    dof_total: int | None = None,
    pool: str | int | Sequence[str] = "auto",
) -> Anova:
    """One-way-per-factor ANOVA of a balanced orthogonal design (``y`` all finite), with pooling.

    ``pool="auto"``: when no error degrees of freedom are left (e.g. five 4-level factors in
    L16(4^5)), pool the factor with the smallest sum of squares, then keep pooling any factor
    whose mean square is below the error mean square (F < 1) -- the usual Taguchi practice.  An
    int pools that many weakest factors; a list pools the named ones.  At least one factor is
    always left unpooled.
    """
    levels = np.asarray(levels, dtype=np.int64)
    y = np.asarray(y, dtype=float)
    if not np.isfinite(y).all():
        raise ValueError("ANOVA needs a finite response in every run")
    grand = y.mean()
    SS_total = float(((y - grand) ** 2).sum())
    dof_total = y.size - 1 if dof_total is None else dof_total
    SS = np.empty(len(factors))
    dof = np.empty(len(factors), dtype=np.int64)
    for j in range(len(factors)):
        lv = np.unique(levels[:, j])
        means = np.array([y[levels[:, j] == v].mean() for v in lv])
        counts = np.array([(levels[:, j] == v).sum() for v in lv])
        SS[j] = float((counts * (means - grand) ** 2).sum())
        dof[j] = lv.size - 1
    SS_e0 = max(SS_total - float(SS.sum()), 0.0)  # unassigned columns (and rounding)
    dof_e0 = int(dof_total - dof.sum())
    if dof_e0 < 0:
        raise ValueError(
            f"the factors need {int(dof.sum())} degrees of freedom, the runs give only {dof_total}"
        )
    pooled = _choose_pool(list(factors), SS, dof, SS_e0, dof_e0, pool)
    mask = np.array([f in pooled for f in factors])
    SS_e = SS_e0 + float(SS[mask].sum())
    dof_e = dof_e0 + int(dof[mask].sum())
    MS = SS / dof
    MS_e = SS_e / dof_e if dof_e > 0 else np.nan
    with np.errstate(divide="ignore", invalid="ignore"):
        F = np.where(mask, np.nan, MS / MS_e)
    p = np.where(
        np.isfinite(F), stats.f.sf(np.where(np.isfinite(F), F, 0.0), dof, max(dof_e, 1)), np.nan
    )
    contribution = 100.0 * SS / SS_total if SS_total > 0 else np.zeros_like(SS)
    return Anova(
        list(factors),
        SS,
        dof,
        MS,
        F,
        p,
        contribution,
        pooled,
        SS_e,
        dof_e,
        SS_total,
        int(dof_total),
    )


def _choose_pool(
    factors: list[str],
    SS: np.ndarray,
    dof: np.ndarray,
    SS_e: float,
    dof_e: int,
    pool: str | int | Sequence[str],
) -> list[str]:
    weakest = [factors[j] for j in np.argsort(SS / dof, kind="stable")]
    if isinstance(pool, str) and pool == "auto":
        chosen: list[str] = [] if dof_e > 0 else weakest[:1]
        while len(chosen) < len(factors) - 1:
            idx = [factors.index(f) for f in chosen]
            ss, df = SS_e + SS[idx].sum(), dof_e + dof[idx].sum()
            nxt = next(f for f in weakest if f not in chosen)
            j = factors.index(nxt)
            if df == 0 or SS[j] / dof[j] >= ss / df:
                break
            chosen.append(nxt)
        return chosen
    if isinstance(pool, int) and not isinstance(pool, bool):
        if not 0 <= pool < len(factors):
            raise ValueError(f"pool must be between 0 and {len(factors) - 1}, got {pool}")
        return weakest[:pool]
    names = [str(f) for f in pool] if not isinstance(pool, str | bool) else [pool]
    unknown = [f for f in names if f not in factors]
    if unknown:
        raise ValueError(f"cannot pool unknown factor(s) {unknown} (factors: {factors})")
    if len(set(names)) >= len(factors):
        raise ValueError("cannot pool every factor: leave at least one")
    return [f for f in factors if f in names]
