"""The top-level keys of every stage's ``results``: one spelling each, with unit and meaning.

A stage's ``results`` (the JSON root attribute of its artefact) holds the numbers the report
and other tools read.  Each key has exactly one spelling across the pipeline (e.g.
``sample_time``, never ``sample_time_s``); units are SI and stated here, not in the key.
docs/artefacts.md is generated from this table, and a test fails when a stage writes a key that
is not listed.  Keys marked "(if ...)" appear only under that condition.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["ResultKey", "RESULT_KEYS", "undocumented"]


@dataclass(frozen=True)
class ResultKey:
    """One top-level key of a stage's results.

    Attributes
    ----------
    unit : str
        SI unit of the value (``""``: dimensionless, text, or a mapping whose entries say).
    meaning : str
        What the value is.
    """

    unit: str
    meaning: str


_K = ResultKey

#: Stage -> key -> unit and meaning.
RESULT_KEYS: dict[str, dict[str, ResultKey]] = {
    "sizing": {
        "bore": _K("m", "piston diameter D (given, or chosen from ISO 3320)"),
        "rod": _K("m", "rod diameter d (given, or chosen)"),
        "annulus_area": _K("m^2", "A_p = pi/4 (D^2 - d^2)"),
        "max_load_pressure": _K("Pa", "load pressure p_L at the max load, F_max / A_p"),
        "required_supply_pressure": _K("Pa", "p_L / load_pressure_ratio: supply the rule asks"),
        "flow_demand": _K("m^3/s", "A_p v_max"),
        "pump_flow_theoretical": _K("m^3/s", "pump displacement x motor speed"),
        "pump_flow": _K("m^3/s", "theoretical pump flow x eta_v"),
        "pump_displacement_needed": _K("m^3/rev", "flow demand / (n eta_v)"),
        "motor_power_needed": _K("W", "max(p_s, p_L / (2/3)) Q_th / eta_m (eta_v cancels)"),
        "valve_pressure_drop": _K("Pa", "p_s - p_L: the valve's drop at the max load"),
        "valve_flow_at_drop": _K("m^3/s", "valve flow at that drop, q_N sqrt(dp / dp_N)"),
        "pressure_line_diameter": _K("m", "sqrt(4 Q / (pi v)), pressure line"),
        "return_line_diameter": _K("m", "return line"),
        "suction_line_diameter": _K("m", "suction line"),
        "hydraulic_stiffness": _K("N/m", "K_h = 4 beta_e A_p^2 / V_t"),
        "omega_h": _K("rad/s", "hydraulic natural frequency sqrt(K_h / m_t)"),
        "omega_h_with_load_spring": _K("rad/s", "sqrt((K_h + K) / m_t)"),
        "sensor_gain": _K("V/N", "K_fF = sensor output span / sensor range"),
        "amplifier_gain": _K("A/V", "K_a = max current / input span"),
        "pipe_wall_needed": _K("m", "Barlow wall thickness for the pressure line"),
        "pipe_velocity": _K("m/s", "mean velocity in the chosen pipe (if a pipe is given)"),
        "cylinder_chosen": _K("", "true if the cylinder was chosen rather than given"),
        "requirements": _K(
            "",
            "max_load, rated_pressure, stroke, max_piston_speed: value (SI), unit, from "
            "(manifest, or the bench key it was derived from)",
        ),
        "checks": _K(
            "", "design checks: name, value, limit, unit, kind (<=, >=), margin, passed, message"
        ),
        "checks_failed": _K("", "names of the failed checks"),
    },
    "pressure_sweep": {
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
        "fits": _K(
            "", "per degree: pressure [Pa], value, interior, r2 of the fit, minimum (verdict)"
        ),
        "optimum_verdict": _K(
            "",
            "the chosen fit's minimum against the data: verdict (supported, displaced, at edge, "
            "spurious), trend, bracket, distance, spacing [Pa], tolerance, reason",
        ),
        "checks": _K(
            "", "checks: name, value, limit, unit, kind (<=, >=), margin, passed, message"
        ),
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
    },
    "orthogonal": {
        "array": _K("", "orthogonal array used, e.g. L16(4^5)"),
        "runs": _K("", "number of runs"),
        "mode": _K("", "simulated, or table (--from-table)"),
        "factors": _K("", "per factor: column, levels (SI), unit, given_as, nominal"),
        "unassigned_columns": _K("", "array columns without a factor"),
        "flags": _K("", "run numbers that were unstable, not settled, saturated, ..."),
        "rank_by": _K("", "response whose range R ranks the factors"),
        "goal": _K("", "min or max: which level mean is best"),
        "ranking": _K("", "factors by R, largest first"),
        "selected": _K("", "factors handed to identification"),
        "not_selected_confounded": _K("", "gain-only factors skipped (if any)"),
        "responses": _K("", "per response: K, k, R, ranking, best_level, unit, anova"),
        "warnings": _K("", "what weakens the analysis (missing values, unbalanced design)"),
        "orthogonal": _K("", "whether the table's design is balanced (table mode)"),
        "checks": _K("", "every check of the stage: name, value, limit, unit, kind, passed"),
        "checks_failed": _K("", "names of the failed checks"),
        "conclusion": _K("", "'ranked', or 'no conclusion' (R ~ 0 or ranking not robust)"),
        "conclusion_reason": _K("", "why there is no conclusion (if none)"),
        "selection_source": _K("", "range (the test's ranking) or fallback"),
        "fallback_rule": _K("", "what the fallback selection is (if selection_source fallback)"),
        "selected_by_range": _K("", "the range selection that was not trusted (if fallback)"),
        "spread": _K("", "requested and used spread of the scale factors, and why (simulated)"),
        "nominal_check": _K("", "nominal linear model vs nonlinear plant, small step (simulated)"),
        "robustness": _K("", "selection under other factor-to-column assignments"),
        "sensitivity": _K("", "d response / d ln p at nominal, beside R (simulated)"),
    },
    "datagen": {
        "operating_pressure": _K("Pa", "supply pressure this stage ran at (settled, valve closed)"),
        "operating_pressure_source": _K(
            "", "where it came from: pressure_sweep, operating_pressure, bench.relief.pressure, ..."
        ),
        "operating_pressure_detail": _K("", "how the source chose it, in words"),
        "relief_setting": _K("Pa", "relief cracking setting simulated for it"),
        "source": _K("", "simulated or imported"),
        "configuration": _K("", "closed_loop or open_loop (simulated)"),
        "loop": _K("", "the loop the record was made in: closed_loop or open_loop (simulated)"),
        "record_rules": _K(
            "", "each derived value (duration, sample_time, hold, levels): used, source, rule"
        ),
        "excitation_band": _K("rad/s", "low and high edge of the excitation's band (simulated)"),
        "checks": _K("", "record against the plant (CHECKS_CONVENTION)"),
        "checks_failed": _K("", "names of the failed checks"),
        "excitation": _K("", "kind, levels and settings of the excitation (simulated)"),
        "noise_std": _K("N", "force-sensor noise standard deviation used (simulated)"),
        "adc": _K("", "ADC bits and range [V], or null (simulated)"),
        "supply_pressure": _K("Pa", "relief setting of the simulation (simulated)"),
        "simulation_sample_time": _K("s", "controller sample time of the simulation"),
        "controller_samples_per_record_sample": _K("", "recording sample time / controller's"),
        "integrator_step": _K("s", "fixed RK4 step inside a controller sample (simulated)"),
        "reachable": _K("", "whether every commanded force was reachable (simulated)"),
        "u_recording": _K("", "how u is recorded when the record is coarser than the controller"),
        "file": _K("", "the imported recording, relative to the manifest (imported)"),
        "sha256": _K("", "digest of the imported file (imported)"),
        "columns": _K("", "column names used (imported)"),
        "units": _K("", "units of the imported columns (imported)"),
        "resampled": _K("", "whether the recording was resampled (imported)"),
        "jitter": _K("", "relative sampling-interval jitter of the recording (imported)"),
        "samples": _K("", "samples in the record"),
        "sample_time": _K("s", "record sample time"),
        "duration": _K("s", "record length"),
        "force": _K("N", "min, max and mean of the recorded force"),
        "u": _K("V", "min, max and rms of the plant input"),
        "noise_rms": _K("N", "rms of recorded minus noise-free force (simulated)"),
        "tracking_rms": _K("N", "rms of command minus force (if there is a command)"),
    },
    "identify": {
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
        "experiment": _K("", "how the record was made: source, configuration, approach"),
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
    },
    "tune": {
        "operating_pressure": _K("Pa", "supply pressure this stage ran at (settled, valve closed)"),
        "operating_pressure_source": _K(
            "", "where it came from: pressure_sweep, operating_pressure, bench.relief.pressure, ..."
        ),
        "operating_pressure_detail": _K("", "how the source chose it, in words"),
        "relief_setting": _K("Pa", "relief cracking setting simulated for it"),
        "model": _K("", "plant model used: source, num, den (V -> V, highest power first)"),
        "sample_time": _K("s", "controller sample time"),
        "computation_delay": _K("", "samples between a measurement and its output (0 or 1)"),
        "duration": _K("s", "simulated time per scenario"),
        "controller_order": _K("", "controllers, in the order run"),
        "scenario_order": _K("", "scenarios, in the order run"),
        "controllers": _K("", "per controller: gains, margins, step cost, exported weights"),
        "metrics": _K("", "scenario -> controller -> segment -> step metrics (s, %, V s)"),
        "table": _K("", "the same metrics as rows: scenario, controller, segment, ..."),
        "bppid_learning": _K("", "per scenario: IAE learning vs frozen [V s], change [%]"),
        "bppid_credit": _K(
            "",
            "learning vs a fixed PID at the network's initial gains and vs the frozen network, "
            "over bppid.credit_seeds networks: per variant statistics (s, %, V s), paired "
            "learning effects, seed 0's values (if bppid is run)",
        ),
        "headline": _K("", "one sentence: the BP-PID's credit, initial gains vs learning"),
        "robustness": _K("", "Monte Carlo over plant spreads: draws, summary, verdict (if on)"),
    },
    "bench": {
        "operating_pressure": _K("Pa", "supply pressure this stage ran at (settled, valve closed)"),
        "operating_pressure_source": _K(
            "", "where it came from: pressure_sweep, operating_pressure, bench.relief.pressure, ..."
        ),
        "operating_pressure_detail": _K("", "how the source chose it, in words"),
        "relief_setting": _K("Pa", "relief cracking setting simulated for it"),
        "target": _K("", "simulator or serial"),
        "identity": _K("", "what the target says it is"),
        "rate": _K("Hz", "loop rate"),
        "samples_per_run": _K("", "samples per controller run"),
        "controllers": _K("", "per controller: first step and every level's metrics, timing"),
        "table": _K("", "per controller: first-step settling_time_2 [s], overshoot [%]"),
        "profile_forces": _K("N", "force command of each profile segment"),
        "force_limit": _K("N", "the force interlock used (default 1.05 x sensor range)"),
        "predicted": _K(
            "",
            "per controller: first-step metrics on tune's model and on the bench's "
            "linearisation (if a tune artefact was read)",
        ),
        "checks": _K("", "the stage's checks (CHECKS_CONVENTION): interlock, overshoot vs tune"),
        "checks_failed": _K("", "names of the failed checks"),
    },
}


def undocumented(stage: str, results: dict) -> list[str]:
    """The keys of ``results`` that :data:`RESULT_KEYS` does not list for ``stage``.

    Parameters
    ----------
    stage : str
        The stage's name.
    results : dict
        That stage's results.

    Returns
    -------
    list of str
        Sorted; empty when every key is documented.
    """
    known = RESULT_KEYS.get(stage, {})
    return sorted(k for k in results if k not in known)
