"""Equation-error least squares with state-variable filtering (SVF).

The model's differential equation ``A(p) y = B(p) u`` (``p = d/dt``, constant term of ``A``
equal to 1) cannot be used on sampled data directly because it needs derivatives of noisy
signals.  Filtering both sides with a low-pass ``F(s)`` of order ``n >= deg A`` gives
``sum_k a_k (p^k F y) = sum_k b_k (p^k F u)``, where every ``p^k F`` is proper and is applied
to the samples exactly: the input with its zero-order-hold equivalent (it is held between
samples) and the output with the first-order-hold one (it is a smooth, sampled signal).
Scaled regressors ``(p/lambda)^k F`` keep the normal equations well conditioned.

The resulting equation error is linear in the TF coefficients, hence linear least squares for
a plain TF and for the structured TF when its free parameters are one gain parameter and/or
``omega_r`` (linear in the gain and in ``1/omega_r``).  Other free parameters enter the
coefficients nonlinearly; then the same equation error is minimised with
``scipy.optimize.least_squares`` (still no simulation).  Equation-error estimates are biased
by output noise (the residual is coloured); they are starting values for the output-error fit.
"""

from __future__ import annotations

import numpy as np
from scipy import optimize
from scipy import signal as sps

from hydrocli.ident.estimate import Estimate, covariance, t_quantile
from hydrocli.ident.model import PlainTF, Structured
from hydrocli.plant.params import GAIN_PARAMETERS

__all__ = ["filtered", "transient_samples", "SVFLeastSquares"]


def _filter_poly(kind: str, cutoff: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    if kind == "poisson":  # lambda^n / (s + lambda)^n
        den = np.poly(np.full(order, -cutoff)).real
        return np.array([cutoff**order]), den
    if kind == "butterworth":
        b, a = sps.butter(order, cutoff, analog=True)
        return np.atleast_1d(b), a
    raise ValueError(f"unknown SVF filter kind {kind!r}; use 'poisson' or 'butterworth'")


def filtered(
    x: np.ndarray, dt: float, n_deriv: int, kind: str, cutoff: float, order: int, hold: str
) -> np.ndarray:
    """Columns ``(p/cutoff)^k F(p) x`` for ``k = 0..n_deriv``, shape ``(x.size, n_deriv + 1)``.

    ``cutoff`` [rad/s] is the corner of the filter ``F`` of family ``kind`` and order ``order``
    (>= ``n_deriv``); ``hold`` is the inter-sample assumption of the discretisation (``zoh``:
    the input is held, ``foh``: the output is linear between samples).
    """
    if order < n_deriv:
        raise ValueError(f"SVF order ({order}) must be >= the model's order ({n_deriv})")
    fb, fa = _filter_poly(kind, cutoff, order)
    cols = np.empty((x.size, n_deriv + 1))
    for k in range(n_deriv + 1):
        num = np.polymul(fb, np.r_[cutoff ** (-k), np.zeros(k)])
        bd, ad, _ = sps.cont2discrete((num, fa), dt, method=hold)
        cols[:, k] = sps.lfilter(np.ravel(bd), ad, x)
    return cols


def transient_samples(kind: str, cutoff: float, order: int, dt: float) -> int:
    """Samples to discard while the filters forget their (inconsistent) zero initial state."""
    settle = (order + 3.0 * np.sqrt(order)) / cutoff
    return int(np.ceil(settle / dt))


class SVFLeastSquares:
    """Equation-error estimator (scikit-learn style: settings in ``__init__``, ``fit`` -> self,
    setting ``estimate_`` and the continuous TF ``num_``, ``den_``).

    ``kind``: the filter ``lambda^n/(s+lambda)^n`` (poisson) or an analog Butterworth low-pass;
    ``cutoff``: its corner ``lambda`` [rad/s], a little above the band of interest; ``order``:
    its order (default: the model's denominator order).
    """

    def __init__(
        self, structure, kind: str = "poisson", cutoff: float = 30.0, order: int | None = None
    ):
        self.structure = structure
        self.kind = kind
        self.cutoff = float(cutoff)
        self.order = order

    def fit(self, u: np.ndarray, y: np.ndarray, dt: float) -> SVFLeastSquares:
        """Estimate the structure's parameters from input ``u`` [V] and output ``y`` [V] sampled
        every ``dt`` [s]; ValueError if the window is too short for the filter transient."""
        s = self.structure
        na, nb = self._orders()
        order = self.order or na
        U = filtered(np.asarray(u, float), dt, nb, self.kind, self.cutoff, order, "zoh")
        Y = filtered(np.asarray(y, float), dt, na, self.kind, self.cutoff, order, "foh")
        skip = transient_samples(self.kind, self.cutoff, order, dt)
        if U.shape[0] - skip < 4 * (na + nb + 2):
            raise ValueError(
                f"window too short for SVF least squares: {U.shape[0]} samples, "
                f"{skip} needed for the filter transient"
            )
        U, Y = U[skip:], Y[skip:]
        if isinstance(s, PlainTF):
            self.estimate_ = self._fit_plain(U, Y)
        elif _is_linear(s):
            self.estimate_ = self._fit_linear(U, Y)
        else:
            self.estimate_ = self._fit_nonlinear(U, Y)
        self.estimate_.notes.append(
            f"SVF {self.kind} order {order}, cutoff {self.cutoff:g} rad/s; first {skip} "
            "samples of the window discarded (filter transient); equation-error standard errors "
            "assume a white equation error and are indicative only"
        )
        self.num_, self.den_ = s.num_den(self.estimate_.values)
        return self

    # ----------------------------------------------------------------- helpers
    def _orders(self) -> tuple[int, int]:
        s = self.structure
        if isinstance(s, PlainTF):
            return s.na, s.nb
        num, den = s.num_den(s.theta0)
        return den.size - 1, num.size - 1

    def _scaled(self, poly: np.ndarray) -> np.ndarray:
        """Coefficients of ``sum c_k s^k`` (highest first) -> weights of ``(s/lambda)^k``."""
        c = np.asarray(poly, float)[::-1]
        return c * self.cutoff ** np.arange(c.size)

    def _fit_plain(self, U: np.ndarray, Y: np.ndarray) -> Estimate:
        s: PlainTF = self.structure
        lam = self.cutoff
        X = np.hstack([U[:, ::-1], -Y[:, :0:-1]])  # columns b_nb..b_0, a_na..a_1 (scaled)
        coef, r, cov_c = _lstsq(X, Y[:, 0])
        dof = X.shape[0] - X.shape[1]
        kb = np.arange(s.nb, -1, -1)
        ka = np.arange(s.na, 0, -1)
        scale = np.concatenate([lam ** (-kb.astype(float)), lam ** (-ka.astype(float))])
        cov = cov_c * np.outer(scale, scale)
        return _linear_estimate(s.names, coef * scale, cov, r, dof, "linear least squares (lstsq)")

    def _fit_linear(self, U: np.ndarray, Y: np.ndarray) -> Estimate:
        """Unknowns: the gain parameter (or 1/K_ce) and/or rho = 1/omega_r."""
        s: Structured = self.structure
        m0 = s.nominal
        num0, _ = m0.num_den()
        # the fixed part of the denominator: hydraulic pair (and the valve lag, if any)
        d_h = s.valve_factor(np.array([1.0 / m0.omega_h**2, 2.0 * m0.xi_h / m0.omega_h, 1.0]))
        n_h = d_h.size
        lam = self.cutoff
        z = Y[:, :n_h] @ self._scaled(d_h)  # D_h(p) F y
        phi_rho = -(Y[:, 1 : n_h + 1] @ self._scaled(d_h)) * lam  # -p D_h(p) F y
        b_part = U @ self._scaled(num0)  # B(p) F u at the nominal gain
        gain_name = next((n for n in s.free if n in GAIN_PARAMETERS), None)
        cols, target = [], z.copy()
        if gain_name is not None:
            g0 = getattr(m0, gain_name)
            lin0 = 1.0 / g0 if gain_name == "K_ce" else g0
            cols.append(b_part / lin0)  # B F u is linear in lin = g (or 1/K_ce)
        else:
            target = target - b_part
        if "omega_r" in s.free:
            cols.append(phi_rho)
        else:
            target = target - phi_rho / m0.omega_r
        X = np.column_stack(cols)
        coef, r, cov_lin = _lstsq(X, target)
        dof = X.shape[0] - X.shape[1]
        physical, jac, names_lin = [], [], []
        if gain_name is not None:
            lin = coef[0]
            physical.append(1.0 / lin if gain_name == "K_ce" else lin)
            jac.append(-1.0 / lin**2 if gain_name == "K_ce" else 1.0)
            names_lin.append(gain_name)
        if "omega_r" in s.free:
            rho = coef[-1]
            physical.append(1.0 / rho)
            jac.append(-1.0 / rho**2)
            names_lin.append("omega_r")
        order = [names_lin.index(n) for n in s.free]
        values = np.array(physical)[order]
        J = np.diag(np.array(jac)[order])
        with np.errstate(invalid="ignore"):
            cov = J @ cov_lin[np.ix_(order, order)] @ J.T  # delta method
        if not np.all(np.isfinite(cov)):
            cov = np.full(cov.shape, np.inf)
        notes = []
        if np.any(values <= 0):
            notes.append("an estimate is not positive: the equation-error fit is not physical")
        how = "linear least squares in (gain, 1/omega_r) (lstsq)"
        return _linear_estimate(s.names, values, cov, r, dof, how, notes)

    def _fit_nonlinear(self, U: np.ndarray, Y: np.ndarray) -> Estimate:
        s: Structured = self.structure
        theta0 = s.theta0

        def resid(q: np.ndarray) -> np.ndarray:
            num, den = s.num_den(theta0 * np.exp(q))
            den_s = self._scaled(den)
            return Y @ (den_s / den_s[0]) - U @ (self._scaled(num) / den_s[0])

        res = optimize.least_squares(resid, np.zeros(theta0.size), x_scale="jac", method="trf")
        values = theta0 * np.exp(res.x)
        dof = U.shape[0] - values.size
        cov_q = covariance(res.jac, res.fun, dof)
        cov = cov_q * np.outer(values, values)
        half = t_quantile(dof) * np.sqrt(np.clip(np.diag(cov_q), 0, None))
        with np.errstate(over="ignore"):  # an undetermined parameter: an unbounded interval
            ci = np.c_[values * np.exp(-half), values * np.exp(half)]
        return Estimate(
            "svf_ls",
            s.names,
            values,
            cov,
            ci,
            float(res.cost),
            dof,
            int(res.nfev),
            int(res.nfev),
            bool(res.status > 0),
            int(res.status),
            "equation error nonlinear in these parameters: least_squares, " + res.message,
        )


def _lstsq(X: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least squares on unit-norm columns (regressors may differ by 20 decades, e.g. 1/K_ce).

    Returns the coefficients, the residual and the coefficients' covariance.
    """
    norms = np.linalg.norm(X, axis=0)
    norms[norms == 0] = 1.0
    Xs = X / norms
    coef_s, *_ = np.linalg.lstsq(Xs, target, rcond=None)
    r = target - Xs @ coef_s
    cov_s = covariance(Xs, r, X.shape[0] - X.shape[1])
    return coef_s / norms, r, cov_s / np.outer(norms, norms)


def _linear_estimate(
    names: tuple[str, ...],
    values: np.ndarray,
    cov: np.ndarray,
    r: np.ndarray,
    dof: int,
    message: str,
    notes: list[str] | None = None,
) -> Estimate:
    """The estimate of a linear least-squares solve, with symmetric 95 % intervals."""
    half = t_quantile(dof) * np.sqrt(np.clip(np.diag(cov), 0, None))
    ci = np.c_[values - half, values + half]
    return Estimate(
        "svf_ls",
        names,
        values,
        cov,
        ci,
        0.5 * float(r @ r),
        dof,
        1,
        1,
        True,
        1,
        message,
        notes or [],
    )


def _is_linear(s: Structured) -> bool:
    return set(s.free) <= set(GAIN_PARAMETERS) | {"omega_r"}
