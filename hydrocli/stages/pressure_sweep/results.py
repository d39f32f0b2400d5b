"""The ``pressure_sweep`` stage's ``results`` keys: one spelling each, with unit and meaning."""

from __future__ import annotations

from hydrocli.stages.base import ResultKey as _K

__all__ = ["RESULT_KEYS"]

RESULT_KEYS: dict[str, _K] = {
    "criterion": _K("", "error measure fitted: iae, late_mean_abs or peak"),
    "degree": _K("", "polynomial degree whose minimum is the optimal pressure"),
    "optimal_pressure": _K("Pa", "fitted minimum of the summed error"),
    "optimal_pressure_interior": _K("", "whether that minimum lies inside the swept range"),
    "raw_best_pressure": _K("Pa", "grid pressure with the least summed error"),
    "raw_best_at_edge": _K("", "whether that grid point is the lowest or highest pressure"),
    "operating_pressure": _K(
        "Pa", "supply pressure passed on to the later stages (operating_pressure: sweep)"
    ),
    "relief_setting": _K("Pa", "relief cracking setting that gives the operating pressure"),
    "operating_pressure_rule": _K(
        "", "which pressure is passed on and why (fitted minimum if supported, else raw best)"
    ),
    "fits": _K("", "per degree: pressure [Pa], value, interior, r2 of the fit, minimum (verdict)"),
    "optimum_verdict": _K(
        "",
        "the chosen fit's minimum against the data: verdict (supported, displaced, at edge, "
        "spurious), trend, bracket, distance, spacing [Pa], tolerance, reason",
    ),
    "checks": _K("", "checks: name, value, limit, unit, kind (<=, >=), margin, passed, message"),
    "fitted_minimum_spread": _K("Pa", "max - min of the fitted minima over the degrees"),
    "by_measure": _K(
        "",
        "per error measure: raw_best_pressure, fitted_minimum [Pa], interior, minimum "
        "(verdict), trend",
    ),
    "monotonic": _K("", "falling / rising if the summed error is monotonic, else no"),
    "summed_error": _K("", "per measure: error summed over the forces, one per pressure"),
    "error_units": _K("", "unit of each error measure (N*s or N)"),
    "unreachable": _K("", "(pressure [Pa], force [N]) pairs the supply cannot reach"),
    "load_pressure_check": _K(
        "", "p_L at the max force vs ratio x optimum: max_force [N], p_L_max, limit [Pa], ..."
    ),
    "checks_failed": _K("", "names of the failed checks"),
    "note": _K("", "how robust the optimum is, in words"),
    "controller": _K(
        "",
        "the study's PID: source (manifest or designed from the bench), gains, output limit "
        "[V] and its rule, margins on the bench's linearisation, how it was designed",
    ),
    "unstable_pressures": _K(
        "Pa", "swept pressures with an unstable loop at some force: left out of fit and choice"
    ),
}
