"""The ``identify`` stage's computation and its :class:`~hydrocli.stages.base.Stage`; what it does
and what it writes: :mod:`hydrocli.stages.identify`."""

from __future__ import annotations

import numpy as np

from hydrocli.ident.evaluate import fit_table
from hydrocli.ident.model import Structured
from hydrocli.outputs import checks_failed
from hydrocli.plant.linear import LinearModel, from_physical
from hydrocli.stages.base import Stage, StageContext, StageOutput
from hydrocli.stages.identify import audit, validation
from hydrocli.stages.identify.data_checks import crossover_agreement, data_checks, experiment_of
from hydrocli.stages.identify.estimation import (
    Fits,
    Record,
    closed_loop_fit,
    estimators,
    fit_unconfounded,
    preprocess,
)
from hydrocli.stages.identify.figures import figures
from hydrocli.stages.identify.free_parameters import estimability, free_parameters
from hydrocli.stages.identify.model_checks import fit_checks, fit_warnings, identifiability_check
from hydrocli.stages.identify.params import REQUIRES, Checks, Params, Plain, Svf, TimeWindow
from hydrocli.stages.identify.report import REPORT
from hydrocli.stages.identify.results import RESULT_KEYS
from hydrocli.stages.identify.summary import summary_markdown
from hydrocli.stages.physics import plant_params, record_controller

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
        with the identified parameters (SI), fit percentages, estimator details and checks.

    Raises
    ------
    hydrocli.errors.InputError
        If the windows do not fit the record or no parameters to identify are known.
    hydrocli.errors.StageError
        If ``require_convergence`` is set and the output-error fit did not converge.
    """
    rec = _record(ctx)
    free, source = free_parameters(params, ctx)
    nominal = from_physical(plant_params(ctx.bench, ctx.inputs)).with_(**params.fixed)
    tau_v = params.valve_time_constant
    tau_v = ctx.bench.valve.time_constant if tau_v is None else tau_v
    prep = preprocess(params, rec.t, rec.u, rec.y)
    ident = estimability(nominal.with_(tau_v=tau_v), free, prep, rec)
    structure, fits, confounded = fit_unconfounded(nominal, free, tau_v, params, rec, prep)
    windows = validation.windows(rec, prep, params)
    table = fit_table(validation.models(structure, fits), windows)
    ds = validation.model_and_fit_datasets(fits, windows, params)
    resid = validation.residual_tests(fits.final_tf, windows, params, ds)
    fit_warnings(fits, table, resid, params)
    a = audit.audit(fits, structure, prep, rec.dg, ctx, params.checks.min_coherence)
    ds |= a.datasets
    checks, not_evaluated = fit_checks(params, table, fits, a.results, structure)
    experiment = experiment_of(rec.dg)
    checks += data_checks(params, experiment, resid, ds, rec.u, rec.y)
    agree = crossover_agreement(a.results, ds, params.checks.max_crossover_error_db)
    checks += [agree] if agree is not None else []
    checks.append(identifiability_check(ident))
    results = {
        **_model_results(fits, structure, nominal, source, confounded),
        "experiment": experiment,
        "sample_time": prep.dt,
        "estimators": estimators(fits),
        "oe_start": fits.pre["start"],
        "initial": params.initial,
        "fit_percent": table,
        "fit_percent_final": table["oe_nls" if fits.model_source == "oe_nls" else "svf_ls"],
        "preprocessing": prep.record,
        "residuals": resid,
        "dc_gain": validation.dc_gain(*fits.final_tf),
        "audit": a.results,
        "checks": checks,
        "checks_failed": checks_failed(checks),
        "checks_not_evaluated": not_evaluated,
        "identifiability": ident,
    }
    closed = closed_loop_fit(params, structure, rec)
    if closed is not None:
        results["closed_loop"] = closed
    return record_controller(StageOutput(ds, results), ctx)


def _record(ctx: StageContext) -> Record:
    """The datagen record with the force as sensor volts."""
    dg = ctx.inputs["datagen"]
    K_fF = ctx.bench.sensor.gain
    t, u, y = (np.asarray(dg[k], float) for k in ("t", "u", "y"))
    return Record(t, u, y * K_fF, float(t[1] - t[0]), K_fF, dg)


def _model_results(
    fits: Fits, structure: Structured, nominal: LinearModel, source: str, confounded: list
) -> dict:
    """The identified model's results: its parameters (SI), structure and where they came from."""
    free = list(structure.free)
    tau_v = structure.tau_v
    return {
        "parameters": {n: float(getattr(fits.final, n)) for n in free},
        "model": fits.final.as_dict(),
        "model_source": fits.model_source,
        "structure": "cylinder TF K (s^2/w_m^2 + 1)/((s/w_r + 1)(s^2/w_h^2 + 2 xi_h s/w_h + 1))"
        + (f" x 1/({tau_v:g} s + 1) (valve lag)" if tau_v > 0 else ""),
        "valve_time_constant": tau_v,
        "free": free,
        "parameters_source": source,
        "confounded": confounded,
        "nominal_parameters": {n: float(getattr(nominal, n)) for n in free},
        "io": "u = controller output [V] -> y = K_fF * force [V]",
    }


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
