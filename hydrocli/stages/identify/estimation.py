"""Identify's estimators on the record: SVF least squares, then the output-error fit started from
it, on the raw and on the preprocessed record; the plain TF beside them; a confounded pair of
free parameters resolved by fixing one; the model handed downstream chosen from the fits."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from hydrocli.errors import HydroWarning, InputError, StageError
from hydrocli.ident import MIN_WINDOW_SAMPLES
from hydrocli.ident.estimate import Estimate
from hydrocli.ident.evaluate import Window, fit_table
from hydrocli.ident.model import PlainTF, Structured
from hydrocli.ident.oe import OutputErrorNLS
from hydrocli.ident.preprocess import Prepared, prepare
from hydrocli.ident.svf import SVFLeastSquares
from hydrocli.outputs import collect_warnings
from hydrocli.plant.linear import LinearModel
from hydrocli.stages.identify.params import Params, TimeWindow


def warn(message: str) -> None:
    """Emit a :class:`~hydrocli.errors.HydroWarning` (the runner files it in the results)."""
    warnings.warn(message, HydroWarning, stacklevel=3)


@dataclass(frozen=True)
class Record:
    """The datagen record as the model sees it: sensor volts out, controller volts in.

    Parameters
    ----------
    t, u, y : numpy.ndarray
        Time [s], plant input [V], sensor voltage K_fF F [V].
    dt : float
        Sample time [s].
    K_fF : float
        Sensor gain [V/N].
    dg : Any
        The datagen artefact (its ``results`` say how the record was made).
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    dt: float
    K_fF: float
    dg: Any


@dataclass
class Fits:
    """The estimates of one run: raw pass, preprocessed pass, plain TF, the model chosen.

    Parameters
    ----------
    raw, pre : dict
        :func:`estimate` results of the raw and the preprocessed pass.
    plain : dict or None
        The plain TF's SVF and output-error estimates.
    final : hydrocli.plant.linear.LinearModel
        The model handed downstream.
    model_source : str
        Which estimator it came from.
    final_tf : tuple
        Its (num, den), valve lag included.
    """

    raw: dict
    pre: dict
    plain: dict | None
    final: LinearModel
    model_source: str
    final_tf: tuple[np.ndarray, np.ndarray]


def preprocess(params: Params, t: np.ndarray, u: np.ndarray, y: np.ndarray) -> Prepared:
    """The record preprocessed, with its estimation and validation windows (unset: halves)."""
    half = 0.5 * (t[-1] + (t[1] - t[0]))
    est = params.estimation if params.estimation is not None else TimeWindow(stop=half)
    val = params.validation if params.validation is not None else TimeWindow(start=half)
    try:
        return prepare(
            t,
            u,
            y,
            (est.start, est.stop),
            (val.start, val.stop),
            params.offset,
            params.lowpass,
            params.lowpass_order,
            params.decimate,
        )
    except ValueError as exc:
        raise InputError(f"stages.identify: {exc}") from None


def fit_unconfounded(
    nominal: LinearModel, free: list[str], tau_v: float, params: Params, rec: Record, prep: Prepared
) -> tuple[Structured, Fits, list[dict]]:
    """Fit; while two free parameters are confounded (``confounded: fix``), fix one and refit.

    Of the most correlated pair the later-listed parameter is fixed at its nominal value (the
    orthogonal ranking and a manifest list name the more important one first); only the kept
    fit's warnings are emitted.
    """
    limit = params.checks.max_parameter_correlation
    confounded: list[dict] = []
    while True:
        structure = Structured(nominal, tuple(free), tau_v)
        with collect_warnings() as found:  # a discarded fit's warnings are dropped with it
            fits = _fit_all(structure, params, rec, prep)
        pair = _most_correlated(fits.pre["oe"], limit)
        if pair is None or params.confounded != "fix" or len(free) < 2:
            for message in found:
                warn(message)
            return structure, fits, confounded
        (a, b), corr = pair
        value = float(getattr(nominal, b))
        confounded.append({"pair": [a, b], "correlation": corr, "fixed": b, "value": value})
        warn(
            f"{a} and {b} are confounded on this record (correlation {corr:+.4f}, above "
            f"{limit:g}): the data determine only their combination, so {b} is fixed at its "
            f"nominal {value:.4g} and the fit repeated with {[n for n in free if n != b]}"
        )
        free = [n for n in free if n != b]


def _most_correlated(e: Estimate, limit: float) -> tuple[tuple[str, str], float] | None:
    """The pair most correlated above ``limit``; a non-finite correlation (rank-deficient
    Jacobian) counts as confounded."""
    c = np.asarray(e.correlation, float)
    best: tuple[tuple[str, str], float] | None = None
    for i in range(len(e.names)):
        for j in range(i + 1, len(e.names)):
            r = float(c[i, j]) if np.isfinite(c[i, j]) else 1.0
            if abs(r) > limit and (best is None or abs(r) > abs(best[1])):
                best = ((e.names[i], e.names[j]), r)
    return best


def _fit_all(structure: Structured, params: Params, rec: Record, prep: Prepared) -> Fits:
    """The raw and preprocessed fits, the model chosen from them, and the plain TF."""
    full = slice(0, rec.t.size)
    raw = estimate(structure, params, rec.u, rec.y, rec.dt, full, "raw")
    pre = estimate(structure, params, prep.u, prep.y, prep.dt, prep.estimation, "")
    final, model_source = _choose(pre, params)
    plain = _plain(params, prep, structure.num_den(pre["oe"].values))
    num, den = final.num_den()
    return Fits(raw, pre, plain, final, model_source, (num, structure.valve_factor(den)))


def estimate(
    structure: Structured,
    params: Params,
    u: np.ndarray,
    y: np.ndarray,
    dt: float,
    est: slice,
    tag: str,
) -> dict[str, Any]:
    """SVF then output error on the window ``est`` of the record (u, y from its start)."""
    n = len(u[est])
    if n < MIN_WINDOW_SAMPLES:
        raise InputError(
            f"stages.identify: the estimation window holds {n} samples at {dt:.4g} s, fewer "
            f"than the {MIN_WINDOW_SAMPLES} identification needs: the record is too short or "
            "too coarse -- leave stages.datagen.duration and sample_time to the bench-derived "
            "design (at least 2000 samples) or widen stages.identify.estimation"
        )
    try:
        svf = SVFLeastSquares(structure, params.svf.kind, params.svf.cutoff, params.svf.order)
        svf.fit(u[est], y[est], dt)
    except ValueError as exc:
        raise InputError(f"stages.identify: {exc}") from None
    e_svf = svf.estimate_
    usable = bool(np.all(np.isfinite(e_svf.values)) and np.all(e_svf.values > 0))
    theta0 = e_svf.values if (params.start == "svf" and usable) else structure.theta0
    start = "svf" if (params.start == "svf" and usable) else "nominal"
    if params.start == "svf" and not usable:
        warn(f"{tag or 'preprocessed'}: SVF estimate not physical; OE from nominal")
    oe = OutputErrorNLS(structure, params.initial, params.max_nfev)
    oe.fit(u[: est.stop], y[est], dt, theta0, start=est.start)
    if not oe.estimate_.converged:
        warn(f"{tag or 'preprocessed'}: output-error fit did not converge ({oe.estimate_.message})")
    return {
        "svf": e_svf,
        "oe": oe.estimate_,
        "svf_tf": (svf.num_, svf.den_),
        "oe_tf": (oe.num_, oe.den_),
        "start": start,
        "structure": structure,
    }


def _plain(params: Params, prep: Prepared, start: tuple) -> dict | None:
    """Plain TF of the manifest's orders: SVF, then OE started from the structured OE model."""
    if params.plain_tf is None:
        return None
    p = PlainTF(params.plain_tf.nb, params.plain_tf.na)
    est = prep.estimation
    svf = SVFLeastSquares(
        p, params.svf.kind, params.svf.cutoff, max(params.svf.order or 0, p.na) or None
    )
    svf.fit(prep.u[est], prep.y[est], prep.dt)
    num, den = _pad_order(start[0], start[1], p.na, prep.dt)
    if p.nb >= num.size - 1 and p.na >= den.size - 1:
        theta0 = p.theta_of(num, den)
    else:
        theta0 = svf.estimate_.values
    # six correlated coefficients need more evaluations than two physical parameters
    oe = OutputErrorNLS(p, params.initial, 3 * params.max_nfev)
    oe.fit(prep.u[: est.stop], prep.y[est], prep.dt, theta0, start=est.start)
    if not oe.estimate_.converged:
        warn(f"plain TF: output-error fit did not converge ({oe.estimate_.message})")
    return {"svf": svf.estimate_, "oe": oe.estimate_, "oe_tf": (oe.num_, oe.den_)}


def _pad_order(num: np.ndarray, den: np.ndarray, na: int, dt: float) -> tuple:
    """Raise the denominator to order ``na`` with lags a decade above the Nyquist frequency.

    The plain TF (fourth order by default) starts from the structure (third order without the
    valve lag): the extra poles lie far outside the data's band, so the start model responds as
    the structure does, with every coefficient non-zero (a zero leading coefficient would drop
    the order in the fit).
    """
    tau = dt / (10.0 * np.pi)
    while den.size - 1 < na:
        den = np.polymul(den, [tau, 1.0])
    return num, den


def _choose(pre: dict, params: Params) -> tuple[LinearModel, str]:
    """The model used downstream: the output-error fit, else the SVF estimate, else nominal."""
    s: Structured = pre["structure"]
    if pre["oe"].converged:
        return s.model(pre["oe"].values), "oe_nls"
    if params.require_convergence:
        raise StageError(
            f"identify: the output-error fit did not converge ({pre['oe'].message}); raise "
            "stages.identify.max_nfev or check the data (require_convergence is set)"
        )
    values = pre["svf"].values
    if np.all(np.isfinite(values)) and np.all(values > 0):
        warn("model/* is the SVF estimate because the output-error fit did not converge")
        return s.model(values), "svf_ls"
    warn("model/* is the nominal model: neither estimator gave a usable result")
    return s.nominal, "nominal"


def estimators(fits: Fits) -> dict:
    """Every estimator's estimate, JSON-able (``results["estimators"]``)."""
    out = {
        "svf_ls": fits.pre["svf"].as_dict(),
        "oe_nls": fits.pre["oe"].as_dict(),
        "raw_svf_ls": fits.raw["svf"].as_dict(),
        "raw_oe_nls": fits.raw["oe"].as_dict(),
    }
    if fits.plain is not None:
        out["plain_tf_svf"] = fits.plain["svf"].as_dict()
        out["plain_tf_oe"] = fits.plain["oe"].as_dict()
    return out


def closed_loop_fit(params: Params, structure: Structured, rec: Record) -> dict | None:
    """Eq. 13 fitted from the force command (as sensor volts) to the force.  That is the closed
    loop's response, not the plant's, so it is reported beside the plant model, never used as
    it."""
    dg = rec.dg
    if not params.closed_loop_fit or "command" not in getattr(dg, "data", {}):
        return None
    r = np.asarray(dg["command"], float) * rec.K_fF
    prep = preprocess(params, rec.t, r, rec.y)
    fit = estimate(structure, params, prep.u, prep.y, prep.dt, prep.estimation, "closed loop")
    windows = {
        name: Window(prep.u, prep.y, prep.dt, getattr(prep, name))
        for name in ("estimation", "validation")
    }
    e = fit["oe"]
    return {
        "io": "force command K_fF r [V] -> K_fF F [V] (closed loop)",
        "parameters": dict(zip(e.names, map(float, e.values), strict=True)),
        "estimator": e.as_dict(),
        "fit_percent": fit_table({"oe_nls": fit["oe_tf"]}, windows)["oe_nls"],
        "num": fit["oe_tf"][0].tolist(),
        "den": fit["oe_tf"][1].tolist(),
    }
