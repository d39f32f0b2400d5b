"""Output-error nonlinear least squares on the zero-order-hold simulation error.

Minimises ``||y - y_hat(theta)||^2`` where ``y_hat`` is the model's exact ZOH response at the
data's sample time (:func:`hydrocli.ident.model.zoh_coefficients`), with
``scipy.optimize.least_squares``.  Physical parameters are fitted in log space (they stay
positive and are scaled alike); a plain TF's coefficients are fitted directly with
``x_scale="jac"``.  Under the ``estimated`` initial-condition convention the initial state is
eliminated by linear least squares inside every residual evaluation (variable projection).
"""

from __future__ import annotations

import numpy as np
from scipy import optimize

from hydrocli.ident.estimate import Estimate, covariance, t_quantile
from hydrocli.ident.model import CONVENTIONS, PlainTF, respond, zoh_coefficients

__all__ = ["OutputErrorNLS"]

#: Residual returned for parameter values whose simulation overflows (an unstable model).
_BLOWUP = 1e6


class OutputErrorNLS:
    """Output-error estimator (settings in ``__init__``; ``fit`` returns self and sets
    ``estimate_``, ``num_``, ``den_``).

    ``initial`` is the initial-condition convention of the simulation during the fit;
    ``max_nfev`` limits residual evaluations, and hitting it is reported as *not converged*.
    """

    def __init__(
        self,
        structure,
        initial: str = "estimated",
        max_nfev: int = 200,
        ftol: float = 1e-10,
        xtol: float = 1e-10,
        gtol: float = 1e-10,
    ):
        if initial not in CONVENTIONS:
            raise ValueError(f"initial must be one of {CONVENTIONS}, got {initial!r}")
        self.structure = structure
        self.initial = initial
        self.max_nfev = int(max_nfev)
        self.ftol, self.xtol, self.gtol = ftol, xtol, gtol

    def fit(
        self,
        u: np.ndarray,
        y: np.ndarray,
        dt: float,
        theta_start: np.ndarray,
        start: int = 0,
    ) -> OutputErrorNLS:
        """Fit to the window ``y`` from ``theta_start`` (e.g. the SVF estimate); ``u`` starts
        ``start`` samples before the window (``carried`` only)."""
        u, y = np.asarray(u, float), np.asarray(y, float)
        if self.initial != "carried":
            u, start = u[start:], 0
        theta_start = np.asarray(theta_start, float)
        plain = isinstance(self.structure, PlainTF)
        if not plain and np.any(theta_start <= 0):
            raise ValueError("output-error start values must be positive (log parametrisation)")

        # relative steps: a plain TF's coefficients span decades, and the finite-difference
        # Jacobian steps in q must be relative to each coefficient's size
        scale = np.where(theta_start != 0, theta_start, 1.0)

        def theta_of(q: np.ndarray) -> np.ndarray:
            with np.errstate(over="ignore"):  # a trial step that far is rejected as inf
                return scale * (1.0 + q) if plain else theta_start * np.exp(q)

        def resid(q: np.ndarray) -> np.ndarray:
            num, den = self.structure.num_den(theta_of(q))
            try:
                with np.errstate(all="ignore"):
                    b, a = zoh_coefficients(num, den, dt)
                    r = y - respond(b, a, u, y, self.initial, start)
            except (np.linalg.LinAlgError, ValueError, OverflowError):  # overflowed on the way
                return np.full(y.size, _BLOWUP)
            if not np.all(np.isfinite(r)):
                return np.full(y.size, _BLOWUP)
            return r

        res = optimize.least_squares(
            resid,
            np.zeros(theta_start.size),
            method="trf",
            x_scale="jac",
            max_nfev=self.max_nfev,
            ftol=self.ftol,
            xtol=self.xtol,
            gtol=self.gtol,
        )
        theta = theta_of(res.x)
        self.estimate_ = self._estimate(res, theta, scale, plain, y.size)
        self.num_, self.den_ = self.structure.num_den(theta)
        return self

    def _estimate(
        self,
        res: optimize.OptimizeResult,
        theta: np.ndarray,
        scale: np.ndarray,
        plain: bool,
        n: int,
    ) -> Estimate:
        """The fit's estimate: covariance and 95 % intervals from the Jacobian at the solution
        (through the log parametrisation, or the relative one of a plain TF), and notes."""
        n_state = (self.structure.num_den(theta)[1].size - 1) if self.initial == "estimated" else 0
        dof = n - theta.size - n_state
        cov_q = covariance(res.jac, res.fun, dof)
        half = t_quantile(dof) * np.sqrt(np.clip(np.diag(cov_q), 0, None))
        if plain:
            with np.errstate(invalid="ignore"):  # inf x 0: a coefficient the data do not fix
                cov = cov_q * np.outer(scale, scale)
            half = half * np.abs(scale)
            ci = np.c_[theta - half, theta + half]
        else:
            cov = cov_q * np.outer(theta, theta)  # delta method from log space
            with np.errstate(over="ignore"):  # an undetermined parameter: an unbounded interval
                ci = np.c_[theta * np.exp(-half), theta * np.exp(half)]
        notes = []
        if not np.all(np.isfinite(cov)):
            notes.append(
                "Jacobian rank deficient at the solution: parameters not identifiable "
                "from these data (standard errors infinite)"
            )
        blown = bool(np.all(res.fun == _BLOWUP))
        if blown:
            notes.append("the simulation overflowed (unstable model) at the final parameters")
        return Estimate(
            "oe_nls",
            tuple(self.structure.names),
            theta,
            cov,
            ci,
            float(res.cost),
            dof,
            int(res.njev or 0),
            int(res.nfev),
            bool(res.status > 0 and not blown),
            int(res.status),
            str(res.message),
            notes,
        )
