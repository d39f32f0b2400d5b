"""The result of an estimator: values, uncertainty and how the solver ended."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import stats

__all__ = ["Estimate", "t_quantile", "covariance"]


@dataclass
class Estimate:
    """Estimated parameters with their linearised uncertainty.

    ``values`` are in each parameter's SI unit, ``cov`` their covariance (``inf`` when not
    identifiable); ``ci95`` are 95 % intervals (Student t on ``dof`` degrees of freedom; for
    log-parametrised fits the interval is computed in log space, so it is asymmetric and stays
    positive).  ``converged`` is the solver's own verdict and is False whenever it stopped on an
    iteration/evaluation limit or failed.
    """

    method: str
    names: tuple[str, ...]
    values: np.ndarray
    cov: np.ndarray
    ci95: np.ndarray  # (n, 2)
    cost: float  # 0.5 * sum of squared residuals at the solution
    dof: int
    iterations: int
    nfev: int
    converged: bool
    status: int
    message: str
    notes: list[str] = field(default_factory=list)

    @property
    def std_error(self) -> np.ndarray:
        """Standard errors, the square roots of the covariance diagonal."""
        return np.sqrt(np.clip(np.diag(self.cov), 0.0, None))

    @property
    def correlation(self) -> np.ndarray:
        """Correlation matrix of the estimates (NaN where a variance is 0)."""
        se = self.std_error
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.cov / np.outer(se, se)

    def as_dict(self) -> dict:
        """JSON-able summary (non-finite numbers become ``None``)."""
        se = self.std_error
        return {
            "method": self.method,
            "parameters": {n: _num(v) for n, v in zip(self.names, self.values, strict=True)},
            "std_error": {n: _num(v) for n, v in zip(self.names, se, strict=True)},
            "relative_std_error": {
                n: _num(s / abs(v)) if v else None
                for n, v, s in zip(self.names, self.values, se, strict=True)
            },
            "ci95": {
                n: [_num(lo), _num(hi)] for n, (lo, hi) in zip(self.names, self.ci95, strict=True)
            },
            "correlation": [[_num(c) for c in row] for row in self.correlation],
            "cost": _num(self.cost),
            "dof": self.dof,
            "iterations": self.iterations,
            "nfev": self.nfev,
            "converged": bool(self.converged),
            "status": int(self.status),
            "message": self.message,
            "notes": list(self.notes),
        }


def _num(v: float) -> float | None:
    v = float(v)
    return v if np.isfinite(v) else None


def t_quantile(dof: int, level: float = 0.95) -> float:
    """Two-sided Student t quantile of a ``level`` interval (at least 1 degree of freedom)."""
    return float(stats.t.ppf(0.5 + level / 2.0, max(dof, 1)))


def covariance(jac: np.ndarray, residual: np.ndarray, dof: int) -> np.ndarray:
    """``s^2 (J^T J)^-1`` with ``s^2 = ||r||^2 / dof``; ``inf`` where ``J`` is rank deficient.

    The columns are normalised first, so parameters of very different magnitude (a plain TF's
    coefficients span decades) are not mistaken for a rank deficiency.
    """
    jac = np.asarray(jac, dtype=float)
    s2 = float(residual @ residual) / max(dof, 1)
    norms = np.linalg.norm(jac, axis=0)
    if not np.all(np.isfinite(jac)) or np.any(norms == 0):
        return np.full((jac.shape[1],) * 2, np.inf)
    js = jac / norms
    jtj = js.T @ js
    try:
        cond = np.linalg.cond(jtj)
    except np.linalg.LinAlgError:
        cond = np.inf
    if not np.isfinite(cond) or cond > 1e14:
        return np.full(jtj.shape, np.inf)
    return s2 * np.linalg.inv(jtj) / np.outer(norms, norms)
