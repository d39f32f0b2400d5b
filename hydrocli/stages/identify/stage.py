"""The ``identify`` stage's computation and its :class:`~hydrocli.stages.base.Stage`; what it does
and what it writes: :mod:`hydrocli.stages.identify`."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from hydrocli.errors import HydroWarning, InputError, StageError
from hydrocli.ident import MIN_WINDOW_SAMPLES
from hydrocli.ident import identifiability as ident_identifiability
from hydrocli.ident.estimate import Estimate
from hydrocli.ident.evaluate import Window, fit_table, simulate_window
from hydrocli.ident.fit import residual_analysis
from hydrocli.ident.model import PlainTF, Structured
from hydrocli.ident.oe import OutputErrorNLS
from hydrocli.ident.preprocess import prepare
from hydrocli.ident.svf import SVFLeastSquares
from hydrocli.outputs import check, checks_failed, collect_warnings
from hydrocli.plant.linear import LinearModel, from_physical
from hydrocli.plant.params import GAIN_PARAMETERS
from hydrocli.stages.base import Dataset, Stage, StageContext, StageOutput
from hydrocli.stages.identify import audit
from hydrocli.stages.identify.data_checks import crossover_agreement, data_checks
from hydrocli.stages.identify.figures import figures
from hydrocli.stages.identify.params import REQUIRES, Checks, Params, Plain, Svf, TimeWindow
from hydrocli.stages.identify.report import REPORT
from hydrocli.stages.identify.results import RESULT_KEYS
from hydrocli.stages.identify.summary import summary_markdown
from hydrocli.stages.physics import plant_params, record_controller

#: Parameters the identifiability analysis looks at beside the free ones.
IDENTIFIABILITY_CANDIDATES = ("K_q", "K_ce", "omega_r", "omega_h", "xi_h")

__all__ = [
    "STAGE",
    "REQUIRES",
    "TimeWindow",
    "Svf",
    "Plain",
    "Checks",
    "Params",
    "Record",
    "Fits",
    "run",
    "figures",
    "summary_markdown",
]


# --------------------------------------------------------------------------- run
def run(params: Params, ctx: StageContext) -> StageOutput:
    """Identify the plant model from the datagen record.

    Parameters
    ----------
    params : Params
        The stage's manifest keys.
    ctx : hydrocli.stages.base.StageContext
        ``ctx.inputs["datagen"]`` is the record (t [s], u [V], y [N]); ``ctx.inputs`` may also
        hold the orthogonal stage's parameter selection; ``ctx.bench`` gives the nominal model
        and the sensor gain [V/N].

    Returns
    -------
    hydrocli.stages.base.StageOutput
        Datasets of the identified models (``model*/num``, ``den``, ``poles``/``zeros`` [rad/s]),
        of the fits per window (``fit/<window>/...`` [V]) and of the residuals; ``results``
        with the identified parameters (SI), fit percentages, estimator details and warnings.

    Raises
    ------
    hydrocli.errors.InputError
        If the windows do not fit the record or no parameters to identify are known.
    hydrocli.errors.StageError
        If ``require_convergence`` is set and the output-error fit did not converge.
    """

    rec = _record(ctx)
    free, source = _free_parameters(params, ctx)
    nominal = from_physical(plant_params(ctx.bench, ctx.inputs)).with_(**params.fixed)
    tau_v = (
        ctx.bench.valve.time_constant
        if params.valve_time_constant is None
        else params.valve_time_constant
    )
    prep = _prepare(params, rec.t, rec.u, rec.y)
    ident = _identifiability(nominal.with_(tau_v=tau_v), free, prep, rec)
    structure, fits, confounded = _fit_unconfounded(nominal, free, tau_v, params, rec, prep)
    free = list(structure.free)
    windows = _windows(rec, prep, params)
    table = fit_table(_models(structure, fits), windows)
    ds = _model_and_fit_datasets(fits, windows, params)
    resid = _residuals(fits.final_tf, windows, params, ds)
    _comment(fits, table, resid, params)
    a = audit.audit(fits, structure, prep, rec.dg, ctx, params.checks.min_coherence)
    ds |= a.datasets
    checks, not_evaluated = _checks(params, table, fits, a.results, structure)
    experiment = _experiment(rec.dg)
    checks += data_checks(params, experiment, resid, ds, rec.u, rec.y)
    agree = crossover_agreement(a.results, ds, params.checks.max_crossover_error_db)
    checks += [agree] if agree is not None else []
    checks.append(_identifiability_check(ident))
    results = {
        "parameters": dict(
            zip(free, map(float, [getattr(fits.final, n) for n in free]), strict=True)
        ),
        "model": fits.final.as_dict(),
        "model_source": fits.model_source,
        "structure": "cylinder TF K (s^2/w_m^2 + 1)/((s/w_r + 1)(s^2/w_h^2 + 2 xi_h s/w_h + 1))"
        + (f" x 1/({tau_v:g} s + 1) (valve lag)" if tau_v > 0 else ""),
        "valve_time_constant": tau_v,
        "free": list(free),
        "parameters_source": source,
        "confounded": confounded,
        "nominal_parameters": {n: float(getattr(nominal, n)) for n in free},
        "io": "u = controller output [V] -> y = K_fF * force [V]",
        "experiment": experiment,
        "sample_time": prep.dt,
        "estimators": _estimators(fits),
        "oe_start": fits.pre["start"],
        "initial": params.initial,
        "fit_percent": table,
        "fit_percent_final": table["oe_nls" if fits.model_source == "oe_nls" else "svf_ls"],
        "preprocessing": prep.record,
        "residuals": resid,
        "dc_gain": _dc_gain(*fits.final_tf),
        "audit": a.results,
        "checks": checks,
        "checks_failed": checks_failed(checks),
        "checks_not_evaluated": not_evaluated,
        "identifiability": ident,
    }
    closed = _closed_loop(params, structure, rec.dg, rec.t, rec.y, rec.K_fF)
    if closed is not None:
        results["closed_loop"] = closed
    return record_controller(StageOutput(ds, results), ctx)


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


def _identifiability(model: Any, free: list[str], prep: Any, rec: Record) -> dict:
    """Which of ``free`` the estimation window can estimate, at nominal, on the window's own
    input (:mod:`hydrocli.ident.identifiability`), beside the orthogonal ranking.

    Advisory: a parameter the analysis finds not estimable gets a warning, not a fixed value
    -- the analysis is local to the nominal model, and a nominal far from the plant can make
    two parameters look like one that the fit then separates (measured: on a 4 s closed-loop
    record, fixing omega_r at nominal because it acts as one with K_q there drops the
    validation fit from above 30 % to 7 %); the fit's own correlation (``confounded``) acts on
    the estimate.  Output noise: the record's (datagen's ``noise_std``), else 0.1 % of the
    output's RMS (hydrocli's choice: a noise-free record would pin everything).
    """

    u, y = prep.u[prep.estimation], prep.y[prep.estimation]
    noise = float((getattr(rec.dg, "results", None) or {}).get("noise_std") or 0.0) * rec.K_fF
    sigma = noise if noise > 0 else 1e-3 * float(np.sqrt(np.mean(np.square(y))))
    names = list(dict.fromkeys([*free, *IDENTIFIABILITY_CANDIDATES]))
    a = ident_identifiability.analyse_model(model, names, u, prep.dt, sigma)
    estimable, doubtful = ident_identifiability.decide(a, free)
    for d in doubtful:
        _warn(f"identifiability at nominal on the estimation window: {d}")
    return {**a.as_dict(), "free": list(free), "free_estimable": estimable}


def _identifiability_check(ident: dict) -> dict:
    """``free_parameters_estimable``: free parameters the estimation window cannot estimate."""
    bad = [n for n in ident["free"] if n not in ident["free_estimable"]]
    why = "; ".join(f"{n}: {ident['reasons'].get(n, 'not estimable')}" for n in bad)
    return check(
        "free_parameters_estimable",
        float(len(bad)),
        0.0,
        "parameters",
        "<=",
        f"at nominal the estimation window can estimate {', '.join(ident['free_estimable'])} "
        f"of the free {', '.join(ident['free'])}" + (f"; not {why}" if bad else ""),
    )


def _record(ctx: StageContext) -> Record:

    dg = ctx.inputs["datagen"]
    K_fF = ctx.bench.sensor.gain
    t, u, y = (np.asarray(dg[k], float) for k in ("t", "u", "y"))
    return Record(t, u, y * K_fF, float(t[1] - t[0]), K_fF, dg)


def _windows_of(params: Params, t: np.ndarray) -> tuple[tuple, tuple]:
    """Estimation and validation windows in s; unset ones are the record's halves."""
    half = 0.5 * (t[-1] + (t[1] - t[0]))
    est = params.estimation if params.estimation is not None else TimeWindow(stop=half)
    val = params.validation if params.validation is not None else TimeWindow(start=half)
    return (est.start, est.stop), (val.start, val.stop)


def _prepare(params: Params, t: np.ndarray, u: np.ndarray, y: np.ndarray):

    est, val = _windows_of(params, t)
    try:
        return prepare(
            t, u, y, est, val, params.offset, params.lowpass, params.lowpass_order, params.decimate
        )
    except ValueError as exc:
        raise InputError(f"stages.identify: {exc}") from None


@dataclass
class Fits:
    """The estimates of one run: raw pass, preprocessed pass, plain TF, the model chosen.

    Parameters
    ----------
    raw, pre : dict
        :func:`_identify` results of the raw and the preprocessed pass.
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
    final_tf: tuple


def _fit_unconfounded(
    nominal: LinearModel,
    free: list[str],
    tau_v: float,
    params: Params,
    rec: Record,
    prep,
) -> tuple[Structured, Fits, list[dict]]:
    """Fit; while two free parameters are confounded (``confounded: fix``), fix one and refit.

    Of the most correlated pair the later-listed parameter is fixed at its nominal value (the
    orthogonal ranking and a manifest list name the more important one first); the fit is
    repeated with the others until no pair exceeds ``checks.max_parameter_correlation``;
    only the kept fit's warnings are emitted.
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
                _warn(message)
            return structure, fits, confounded
        (a, b), corr = pair
        value = float(getattr(nominal, b))
        confounded.append({"pair": [a, b], "correlation": corr, "fixed": b, "value": value})
        _warn(
            f"{a} and {b} are confounded on this record (correlation {corr:+.4f}, above "
            f"{limit:g}): the data determine only their combination, so {b} is fixed at its "
            f"nominal {value:.4g} and the fit repeated with {[n for n in free if n != b]}"
        )
        free = [n for n in free if n != b]


def _warn(message: str) -> None:
    """Emit a :class:`~hydrocli.errors.HydroWarning` (the runner files it in the results)."""
    warnings.warn(message, HydroWarning, stacklevel=3)


def _most_correlated(e: Estimate, limit: float) -> tuple[tuple[str, str], float] | None:
    """The pair of parameters most correlated above ``limit`` (Fisher information), if any.

    A non-finite correlation (rank-deficient Jacobian) counts as confounded.
    """

    c = np.asarray(e.correlation, float)
    best: tuple[tuple[str, str], float] | None = None
    for i in range(len(e.names)):
        for j in range(i + 1, len(e.names)):
            r = float(c[i, j]) if np.isfinite(c[i, j]) else 1.0
            if abs(r) > limit and (best is None or abs(r) > abs(best[1])):
                best = ((e.names[i], e.names[j]), r)
    return best


def _fit_all(structure, params: Params, rec: Record, prep) -> Fits:
    """The raw and preprocessed fits, the model chosen from them, and the plain TF."""
    full = slice(0, rec.t.size)
    raw = _identify(structure, params, rec.u, rec.y, rec.dt, full, "raw")
    pre = _identify(structure, params, prep.u, prep.y, prep.dt, prep.estimation, "")
    final, model_source = _choose(pre, params)
    plain = _plain(params, prep, structure.num_den(pre["oe"].values))
    num, den = final.num_den()
    return Fits(raw, pre, plain, final, model_source, (num, structure.valve_factor(den)))


def _models(structure, fits: Fits) -> dict:
    models = {
        "nominal": structure.num_den(structure.theta0),
        "svf_ls": fits.pre["svf_tf"],
        "oe_nls": fits.pre["oe_tf"],
        "raw_oe_nls": fits.raw["oe_tf"],
    }
    if fits.plain is not None:
        models["plain_tf"] = fits.plain["oe_tf"]
    return models


def _windows(rec: Record, prep, params: Params) -> dict[str, Window]:

    u, y, dt = rec.u, rec.y, rec.dt
    return {
        "raw_full": Window(u, y, dt, slice(0, rec.t.size)),
        "raw_estimation": Window(u, y, dt, _rescale(prep.estimation, params.decimate)),
        "raw_validation": Window(u, y, dt, _rescale(prep.validation, params.decimate)),
        "estimation": Window(prep.u, prep.y, prep.dt, prep.estimation),
        "validation": Window(prep.u, prep.y, prep.dt, prep.validation),
    }


def _model_and_fit_datasets(fits: Fits, windows: dict, params: Params) -> dict[str, Dataset]:
    ds = _model_datasets(
        "model", *_num_den(fits.final_tf), "identified plant G(s), u [V] -> sensor [V]"
    )
    ds |= _model_datasets("model_svf", *_num_den(fits.pre["svf_tf"]), "SVF equation-error model")
    ds |= _model_datasets(
        "model_raw", *_num_den(fits.raw["oe_tf"]), "output-error model on the raw record"
    )
    if fits.plain is not None:
        ds |= _model_datasets(
            "model_plain", *_num_den(fits.plain["oe_tf"]), "plain TF, output error"
        )
    ds |= _fit_datasets(
        {
            "raw_full": fits.raw["oe_tf"],
            "estimation": fits.final_tf,
            "validation": fits.final_tf,
        },
        windows,
        params.initial,
    )
    return ds


def _residuals(final_tf: tuple, windows: dict, params: Params, ds: dict) -> dict:
    """Residual tests of the final model on both windows (datasets added to ``ds``)."""

    resid = {}
    for name in ("estimation", "validation"):
        w = windows[name]
        e = w.y_win - simulate_window(*_num_den(final_tf), w, "estimated")
        ra = residual_analysis(e, w.u[w.sl], params.residual_lags)
        resid[name] = {k: v for k, v in ra.items() if np.ndim(v) == 0}
        for key in ("lags", "autocorr", "xlags", "xcorr"):
            ds[f"residuals/{name}/{key}"] = Dataset(ra[key], "", f"{key} of the {name} residuals")
        ds[f"residuals/{name}/e"] = Dataset(e, "V", f"residual y - y_hat ({name}, estimated IC)")
    return resid


def _estimators(fits: Fits) -> dict:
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


def _experiment(dg: Any) -> dict:
    """How the record was made (``configuration``: closed or open loop, None if nobody says)."""
    r = getattr(dg, "results", {}) or {}
    source = r.get("source", "unknown")
    configuration = r.get("configuration") or (
        "closed_loop" if "command" in getattr(dg, "data", {}) else None
    )
    origin = r.get("configuration_source") or ("datagen" if configuration else None)
    return {
        "source": source,
        "configuration": configuration,
        "configuration_source": origin,
        "approach": "direct: u -> y (the controller output, or the excitation, is the input)",
    }


def _checks(
    params: Params, table: dict, fits: Fits, a: dict, structure: Structured
) -> tuple[list[dict], list[dict]]:
    """The stage's conclusions against their thresholds, and those that cannot be evaluated.

    Returns ``(checks, not_evaluated)`` (CHECKS_CONVENTION); each entry of ``not_evaluated``
    has the check's ``name`` and the ``reason``.
    """

    c = params.checks
    src = "oe_nls" if fits.model_source == "oe_nls" else "svf_ls"
    fit = table[src]["validation"][params.initial]
    fit = float("nan") if fit is None else fit
    out = [
        check(
            "validation_fit",
            fit,
            c.min_validation_fit,
            "%",
            ">=",
            f"validation fit {fit:.1f} % ({params.initial} initial state) "
            + ("meets" if fit >= c.min_validation_fit else "is below")
            + f" the {c.min_validation_fit:g} % trust threshold",
        )
    ]
    e = fits.pre["oe" if src == "oe_nls" else "svf"]
    rse = 100.0 * float(np.max(e.std_error / np.abs(e.values))) if fits.final else float("nan")
    worst = e.names[int(np.argmax(e.std_error / np.abs(e.values)))]
    out.append(
        check(
            "relative_std_error",
            rse,
            100.0 * c.max_relative_std_error,
            "%",
            "<=",
            f"largest relative standard error {rse:.3g} % ({worst}) against "
            f"{100 * c.max_relative_std_error:g} %",
        )
    )
    gain, not_evaluated = _dc_gain_check(c, a, structure)
    return [*out, *gain, _crossover_check(a)], not_evaluated


def _dc_gain_check(c: Checks, a: dict, structure: Structured) -> tuple[list[dict], list[dict]]:
    """The static gain against the linearisation's: the check, or why it cannot be made."""
    dc = a["dc_gain"]
    if not any(n in GAIN_PARAMETERS for n in structure.free):
        ratio = dc.get("ratio")
        reason = (
            f"no free parameter ({', '.join(structure.free)}) moves the static "
            "gain: the model's gain is the nominal "
            f"{dc['model']:.3g}, not identified"
            + (f" (ratio to the linearisation {ratio:.3g})" if ratio is not None else "")
            + "; free one of "
            + ", ".join(GAIN_PARAMETERS)
        )
        return [], [{"name": "dc_gain_factor", "reason": reason}]
    if dc.get("ratio") is None:
        reason = "no truth: imported record (no linearisation)"
        return [], [{"name": "dc_gain_factor", "reason": reason}]
    ratio = dc["ratio"]
    factor = max(ratio, 1.0 / ratio) if ratio > 0 else float("inf")
    gain = check(
        "dc_gain_factor",
        factor,
        c.max_dc_gain_factor,
        "x",
        "<=",
        f"identified static gain {dc['model']:.3g} vs the simulator's linearisation "
        f"{dc['linearisation']:.3g} at {a['operating_point']['force'] / 1e3:.3g} kN: "
        f"off by {factor:.3g}x (limit {c.max_dc_gain_factor:g}x); the record lasts "
        f"{a['record']['duration']:.3g} s, seeing the slowest pole "
        f"(tau {a['record']['slowest_time_constant']:.3g} s) needs about "
        f"{a['record']['record_needed']:.3g} s",
    )
    return [gain], []


def _crossover_check(a: dict) -> dict:
    """The study loop's crossover on the model inside the validated band (either edge)."""
    wc, band = a["crossover"]["model"], a["band"]
    if wc is not None and wc < band["low"]:
        return check(
            "crossover_in_band",
            wc,
            band["low"],
            "rad/s",
            ">=",
            f"loop crossover {wc:.4g} rad/s (the study's PID on the model) below the validated "
            f"band's bottom {band['low']:.4g} rad/s ({band['low_reason']}): the margins rest on "
            "dynamics the data do not show",
        )
    return check(
        "crossover_in_band",
        float("nan") if wc is None else wc,
        band["high"],
        "rad/s",
        "<=",
        "the study's loop on the model never reaches unit gain"
        if wc is None
        else f"loop crossover {wc:.4g} rad/s (the study's PID on the model) "
        + ("inside" if wc <= band["high"] else "above")
        + f" the validated band's top {band['high']:.4g} rad/s ({band['high_reason']}): "
        + ("identified" if wc <= band["high"] else "the margins rest on assumed dynamics"),
    )


def _comment(fits: Fits, table: dict, resid: dict, params: Params) -> None:
    """What weakens the fit: a note on non-white residuals, warnings on collinear parameters,
    an undetermined plain TF and a nominal model worse than the record's mean."""
    if resid["validation"]["autocorr_outside"] > 0.01 * params.residual_lags + 1:
        fits.pre["oe"].notes.append(
            "validation residuals are not white (autocorrelation outside the 99 % bound): the "
            "model misses dynamics or nonlinearity, and the standard errors, which assume white "
            "residuals, understate the real uncertainty"
        )
    _collinearity(fits.pre["oe"], params.checks.max_parameter_correlation)
    _plain_uncertainty(fits.plain, params)
    _nominal_note(table, params)


def _plain_uncertainty(plain: dict | None, params: Params) -> None:
    """Say so when the plain TF's coefficients are not determined by the data."""

    if plain is None:
        return
    e = plain["oe"]
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = e.std_error / np.abs(e.values)
    worst = float(np.nanmax(rel)) if np.any(np.isfinite(rel)) else float("inf")
    if not worst <= params.checks.max_relative_std_error:
        _warn(
            f"plain TF {params.plain_tf.nb}/{params.plain_tf.na}: relative standard errors "  # type: ignore[union-attr]
            f"up to {100 * worst:.3g} % (> {100 * params.checks.max_relative_std_error:g} %): "
            "these data do not determine its coefficients (over-parametrised); compare its "
            "fit, not its numbers"
        )


def _nominal_note(table: dict, params: Params) -> None:
    """Explain a nominal model that fits worse than the record's mean (fit < 0 %)."""
    fit = (table.get("nominal", {}).get("raw_full") or {}).get(params.initial)
    if fit is not None and fit < 0:
        _warn(
            f"the nominal model (the bench's cylinder TF linearised at zero load) fits {fit:.0f} % "
            "on the raw record, worse than the record's mean: simulated open loop from u, its "
            "slow leakage pole integrates every input offset the linearisation does not "
            "predict (the valve's load-dependent flow gain, the controller's holding "
            "command) into a drift; the audit compares models in the frequency domain instead"
        )


def _free_parameters(params: Params, ctx: StageContext) -> tuple[list[str], str]:
    """Manifest ``parameters`` win; else the orthogonal selection; else an error."""

    if params.parameters is not None:
        return list(params.parameters), "manifest"
    orth = ctx.inputs.get("orthogonal")
    if orth is None:
        raise InputError(
            "stages.identify: no parameters to identify: set stages.identify.parameters, or add "
            "the orthogonal artefact to stages.identify.reads"
        )
    selected = list(orth.results.get("selected") or [])
    fields = LinearModel.__dataclass_fields__
    free: list[str] = []
    for n in selected:
        if n not in fields:
            _warn(f"orthogonal selection {n!r} is not a model parameter: skipped")
        elif n in GAIN_PARAMETERS and any(f in GAIN_PARAMETERS for f in free):
            _warn(f"{n} is confounded with {free} through the gain: kept at nominal")
        else:
            free.append(n)
    if not free:
        raise InputError(
            f"{orth.path}: the orthogonal artefact selects no usable parameter ({selected}); "
            "set stages.identify.parameters"
        )
    gain = params.gain_parameter
    if gain is not None and not any(f in GAIN_PARAMETERS for f in free):
        free.append(gain)
        _warn(
            f"the orthogonal selection {free[:-1]} has no parameter that moves the static "
            f"gain: {gain} is freed beside it (stages.identify.gain_parameter)"
        )
    if params.slow_pole and "omega_r" not in free:
        free.append("omega_r")
        _warn(
            f"the orthogonal selection {selected} leaves out the slow pole omega_r, which sets "
            "the static gain with the gain parameter: it is freed too (stages.identify.slow_pole)"
        )
    return free, "orthogonal"


def _identify(structure, params, u, y, dt, est: slice, tag) -> dict[str, Any]:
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
        _warn(f"{tag or 'preprocessed'}: SVF estimate not physical; OE from nominal")
    oe = OutputErrorNLS(structure, params.initial, params.max_nfev)
    oe.fit(u[: est.stop], y[est], dt, theta0, start=est.start)
    if not oe.estimate_.converged:
        _warn(
            f"{tag or 'preprocessed'}: output-error fit did not converge ({oe.estimate_.message})"
        )
    return {
        "svf": e_svf,
        "oe": oe.estimate_,
        "svf_tf": (svf.num_, svf.den_),
        "oe_tf": (oe.num_, oe.den_),
        "start": start,
        "structure": structure,
    }


def _closed_loop(params: Params, structure, dg, t, y, K_fF) -> dict | None:
    """Eq. 13 fitted from the force command (as sensor volts) to the force.  That is the closed
    loop's response, not the plant's, so it is reported beside the plant model, never used as
    it."""

    if not params.closed_loop_fit or "command" not in getattr(dg, "data", {}):
        return None
    r = np.asarray(dg["command"], float) * K_fF
    prep = _prepare(params, t, r, y)
    fit = _identify(structure, params, prep.u, prep.y, prep.dt, prep.estimation, "closed loop")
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


def _plain(params: Params, prep, start: tuple) -> dict | None:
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
        _warn(f"plain TF: output-error fit did not converge ({oe.estimate_.message})")
    return {"svf": svf.estimate_, "oe": oe.estimate_, "oe_tf": (oe.num_, oe.den_)}


def _pad_order(num: np.ndarray, den: np.ndarray, na: int, dt: float) -> tuple:
    """Raise the denominator to order ``na`` with lags a decade above the Nyquist frequency.

    The start model of a plain TF of higher order than the structure (Eq. 13 without the
    valve lag is third order, the default plain TF fourth): the extra poles are far outside
    the data's band, so the start model's response is the structure's, with every
    coefficient non-zero (a zero leading coefficient would drop the order in the fit).
    """

    tau = dt / (10.0 * np.pi)
    while den.size - 1 < na:
        den = np.polymul(den, [tau, 1.0])
    return num, den


def _collinearity(e: Estimate, limit: float) -> None:
    """Warn when two parameters are nearly collinear: the data fix mainly a combination."""

    c = e.correlation
    for i in range(len(e.names)):
        for j in range(i + 1, len(e.names)):
            if np.isfinite(c[i, j]) and abs(c[i, j]) > limit:
                _warn(
                    f"{e.names[i]} and {e.names[j]} are nearly collinear (correlation "
                    f"{c[i, j]:+.4f}): these data determine mainly their combination"
                )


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
        _warn("model/* is the SVF estimate because the output-error fit did not converge")
        return s.model(values), "svf_ls"
    _warn("model/* is the nominal model: neither estimator gave a usable result")
    return s.nominal, "nominal"


def _rescale(sl: slice, factor: int) -> slice:
    return slice(sl.start * factor, sl.stop * factor)


def _dc_gain(num: np.ndarray, den: np.ndarray) -> float | None:
    return float(num[-1] / den[-1]) if den[-1] != 0 else None


def _pairs(z: np.ndarray) -> np.ndarray:

    z = np.sort_complex(np.asarray(z, complex))
    return np.c_[z.real, z.imag] if z.size else np.zeros((0, 2))


def _num_den(tf: Any) -> tuple[np.ndarray, np.ndarray]:
    num, den = tf  # a (numerator, denominator) pair, highest power of s first
    return num, den


def _model_datasets(prefix: str, num, den, what: str) -> dict[str, Dataset]:

    num, den = np.asarray(num, float), np.asarray(den, float)
    out = {
        f"{prefix}/num": Dataset(num, "", f"{what}: numerator, highest power of s first"),
        f"{prefix}/den": Dataset(den, "", f"{what}: denominator, highest power of s first"),
        f"{prefix}/poles": Dataset(_pairs(np.roots(den)), "rad/s", f"{what}: poles [re, im]"),
        f"{prefix}/zeros": Dataset(_pairs(np.roots(num)), "rad/s", f"{what}: zeros [re, im]"),
    }
    dc = _dc_gain(num, den)
    out[f"{prefix}/dc_gain"] = Dataset(
        np.float64(np.nan if dc is None else dc), "V/V", f"{what}: static gain"
    )
    return out


def _fit_datasets(tfs: dict, windows: dict[str, Window], initial: str) -> dict[str, Dataset]:

    ds: dict[str, Dataset] = {}
    for name, tf in tfs.items():
        w = windows[name]
        t = (np.arange(w.sl.start, w.sl.stop)) * w.dt
        ds[f"fit/{name}/t"] = Dataset(t, "s", f"time of the {name} window")
        ds[f"fit/{name}/y"] = Dataset(w.y_win, "V", f"measured sensor voltage ({name})")
        convs = ("zero", "carried", "estimated") if name == "validation" else (initial,)
        for conv in convs:
            which = "raw-record model" if name.startswith("raw") else "final model"
            ds[f"fit/{name}/y_hat_{conv}"] = Dataset(
                simulate_window(*_num_den(tf), w, conv), "V", f"{which} output ({name}, {conv} IC)"
            )
    return ds


STAGE = Stage(
    name="identify",
    params=Params,
    requires=REQUIRES,
    run=run,
    figures=figures,
    summary=summary_markdown,
    result_keys=RESULT_KEYS,
    report=REPORT,
)
