"""The ``identify`` stage's ``results`` keys: one spelling each, with its SI unit and meaning."""

from __future__ import annotations

from hydrocli.stages.base import ResultKey as _K

__all__ = ["RESULT_KEYS"]

RESULT_KEYS: dict[str, _K] = {
    "operating_pressure": _K("Pa", "supply pressure this stage ran at (settled, valve closed)"),
    "operating_pressure_source": _K(
        "", "where it came from: pressure_sweep, operating_pressure, bench.relief.pressure, ..."
    ),
    "operating_pressure_detail": _K("", "how the source chose it, in words"),
    "relief_setting": _K("Pa", "relief cracking setting simulated for it"),
    "parameters": _K("SI", "identified values of the free parameters"),
    "model": _K("SI", "every LinearModel parameter of the model used downstream"),
    "model_source": _K("", "oe_nls, or svf_ls if the output-error fit did not converge"),
    "structure": _K("", "model structure (Eq. 13, with the valve lag if any)"),
    "valve_time_constant": _K("s", "known spool lag added to Eq. 13 (0: none)"),
    "free": _K("", "names of the free parameters"),
    "parameters_source": _K("", "manifest or orthogonal: who chose the free parameters"),
    "nominal_parameters": _K("SI", "the free parameters at the bench's linearisation"),
    "io": _K("", "input and output of the fitted model"),
    "sample_time": _K("s", "sample time of the (preprocessed) data"),
    "initial": _K("", "initial-condition convention of the output-error fit"),
    "estimators": _K("", "per estimator: parameters, std errors, 95 % intervals, cost, ..."),
    "oe_start": _K("", "start values of the output-error fit: svf or nominal"),
    "fit_percent": _K("%", "per model, window and initial-condition convention"),
    "fit_percent_final": _K("%", "fit_percent of the model used downstream"),
    "preprocessing": _K("", "windows (start_s, stop_s [s], samples), offset, filter, ..."),
    "residuals": _K("", "whiteness and cross-correlation tests per window"),
    "dc_gain": _K("V/V", "DC gain of the model used downstream"),
    "warnings": _K("", "what weakens the identification"),
    "closed_loop": _K("", "Eq. 13 fitted from force command to force (if closed_loop_fit)"),
    "experiment": _K(
        "",
        "how the record was made: source, configuration (closed/open loop) and where that "
        "comes from (datagen, declared, the command column, or detected from the input "
        "answering the output: feedback_test's partial correlation and z), approach",
    ),
    "audit": _K(
        "",
        "model against the truth (simulated: the linearisation at the operating point) "
        "and the data: band [rad/s], dc_gain, errors [dB, deg], poles [rad/s], crossover "
        "[rad/s], record [s]",
    ),
    "checks": _K("", "each conclusion against its threshold (name, value, limit, passed)"),
    "checks_failed": _K("", "names of the failed checks"),
    "checks_not_evaluated": _K("", "checks that cannot be evaluated here: name, reason"),
    "confounded": _K(
        "", "parameters fixed at nominal as confounded: pair, correlation, fixed, value (SI)"
    ),
    "controller": _K(
        "",
        "the study's PID: source (manifest or designed from the bench), gains, output limit "
        "[V] and its rule, margins on the bench's linearisation, how it was designed",
    ),
}
