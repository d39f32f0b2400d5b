"""Identify's judgement of the model: the checks against their thresholds (validation fit,
relative standard error, static gain against the linearisation, loop crossover inside the
validated band, free parameters estimable) and the warnings on what weakens the fit."""

from __future__ import annotations

import numpy as np

from hydrocli.ident.estimate import Estimate
from hydrocli.ident.model import Structured
from hydrocli.outputs import check
from hydrocli.plant.params import GAIN_PARAMETERS
from hydrocli.stages.identify.estimation import Fits, warn
from hydrocli.stages.identify.params import Checks, Params


def fit_checks(
    params: Params, table: dict, fits: Fits, a: dict, structure: Structured
) -> tuple[list[dict], list[dict]]:
    """The model's checks (CHECKS_CONVENTION), and those that cannot be evaluated (each a
    ``name`` and the ``reason``); ``a`` is ``results["audit"]``."""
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


def identifiability_check(ident: dict) -> dict:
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


# --------------------------------------------------------------------------- warnings
def fit_warnings(fits: Fits, table: dict, resid: dict, params: Params) -> None:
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


def _collinearity(e: Estimate, limit: float) -> None:
    """Warn when two parameters are nearly collinear: the data fix mainly a combination."""
    c = e.correlation
    for i in range(len(e.names)):
        for j in range(i + 1, len(e.names)):
            if np.isfinite(c[i, j]) and abs(c[i, j]) > limit:
                warn(
                    f"{e.names[i]} and {e.names[j]} are nearly collinear (correlation "
                    f"{c[i, j]:+.4f}): these data determine mainly their combination"
                )


def _plain_uncertainty(plain: dict | None, params: Params) -> None:
    """Say so when the plain TF's coefficients are not determined by the data."""
    if plain is None:
        return
    e = plain["oe"]
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = e.std_error / np.abs(e.values)
    worst = float(np.nanmax(rel)) if np.any(np.isfinite(rel)) else float("inf")
    if not worst <= params.checks.max_relative_std_error:
        warn(
            f"plain TF {params.plain_tf.nb}/{params.plain_tf.na}: relative standard errors "  # type: ignore[union-attr]
            f"up to {100 * worst:.3g} % (> {100 * params.checks.max_relative_std_error:g} %): "
            "these data do not determine its coefficients (over-parametrised); compare its "
            "fit, not its numbers"
        )


def _nominal_note(table: dict, params: Params) -> None:
    """Explain a nominal model that fits worse than the record's mean (fit < 0 %)."""
    fit = (table.get("nominal", {}).get("raw_full") or {}).get(params.initial)
    if fit is not None and fit < 0:
        warn(
            f"the nominal model (the bench's cylinder TF linearised at zero load) fits {fit:.0f} % "
            "on the raw record, worse than the record's mean: simulated open loop from u, its "
            "slow leakage pole integrates every input offset the linearisation does not "
            "predict (the valve's load-dependent flow gain, the controller's holding "
            "command) into a drift; the audit compares models in the frequency domain instead"
        )
