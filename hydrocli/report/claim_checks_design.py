"""The paper audit's checks of the design, the pressure sweep and the model (Fig. 1-4, Eq. 1-13).

Each ``_check_<key>`` registers itself in :data:`hydrocli.report.claims.CHECKS` under its
claim's key; :mod:`hydrocli.report.claims` imports this module so that
:func:`~hydrocli.report.claims.evaluate` sees every check.  Nothing here is public.
"""

from __future__ import annotations

import math

import numpy as np

from hydrocli import artefacts, paper
from hydrocli.doe.optimum import judge_minimum
from hydrocli.errors import HydroError
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.plant import nonlinear as nl
from hydrocli.report.claims import (
    DASH,
    DIFFERS,
    REPRODUCED,
    SELF,
    UNTESTABLE,
    Absent,
    Evidence,
    Outcome,
    _check,
    _check_by_name,
    _conv,
    _mpa,
    _pct,
    _sweep_iae,
    _variation,
)
from hydrocli.report.paper_maths import (
    inlet_pressure_table1,
    optimum_load_limit,
    sensor_gain_with_g0,
    valve_coefficient_ratio,
)
from hydrocli.stages.physics import pid_settings, plant_params
from hydrocli.stages.pressure_sweep.choice import fitted_minimum
from hydrocli.stages.pressure_sweep.params import Params as SweepParams
from hydrocli.stages.pressure_sweep.sweep import error_measures, simulate_cells

__all__: list[str] = []


# --------------------------------------------------------------------------- design
@_check
def _check_design_requirements(ev: Evidence) -> Outcome:
    r = ev.r("sizing")
    load = r["max_load_pressure"] * r["annulus_area"]
    return (
        f"max load {load / 1e3:.3g} kN, stroke and rating from the manifest",
        UNTESTABLE,
        "design inputs: this run takes the manifest's requirements (the paper manifest states "
        "the paper's 6 MPa, 10 kN, 100 mm)",
    )


@_check
def _check_fig1_circuit(ev: Evidence) -> Outcome:
    return (
        DASH,
        UNTESTABLE,
        "a schematic; the simulator models the same circuit (fixed pump, relief valve, "
        "servo valve, symmetric cylinder, lines); the hydraulic lock and solenoid valve are "
        "not modelled",
    )


@_check
def _check_table1_components(ev: Evidence) -> Outcome:
    r = ev.r("sizing")
    checks = [c for c in r["checks"] if c["name"] != "load_pressure_within_2/3_supply"]
    failed = [c["name"] for c in checks if not c["passed"]]
    measured = f"{len(checks) - len(failed)} of {len(checks)} component checks pass"
    if failed:
        measured += f"; failed: {', '.join(failed)}"
    return (
        measured,
        REPRODUCED if not failed else DIFFERS,
        "this run's sizing checks Table 1's pump, motor, valve, relief and pipe against the "
        "requirements (the 2/3 rule is its own row)",
    )


@_check
def _check_load_pressure_rule(ev: Evidence) -> Outcome:
    r = ev.r("sizing")
    c = _check_by_name(r, "load_pressure_within_2/3_supply")
    p_l = inlet_pressure_table1()
    p_max = paper.value("max_working_pressure")
    ratio = paper.value("load_pressure_ratio")
    return (
        f"p_L = {_mpa(c['value'])} vs 2/3 p_s = {_mpa(c['limit'])}: "
        + ("passes" if c["passed"] else "fails"),
        SELF,
        f"with Table 1's cylinder the paper's 10 kN needs p_L = {_mpa(p_l)}, above 2/3 of "
        f"its own 6.375 MPa maximum ({_mpa(ratio * p_max)}) and of its 6 MPa rating "
        f"({_mpa(ratio * paper.value('rated_pressure'))}): the rule it states does not hold "
        "for the bench it builds",
    )


@_check
def _check_max_inlet_pressure(ev: Evidence) -> Outcome:
    r = ev.r("sizing")
    p_l = inlet_pressure_table1()
    rod = paper.implied_rod(paper.value("bore"), paper.value("max_load"), 4.25e6)
    return (
        f"{_mpa(r['max_load_pressure'])} (this run's sizing)",
        SELF,
        f"10 kN / (pi/4 (63^2 - 35^2) mm^2) = {_mpa(p_l)}, not 4.25 MPa; 4.25 MPa would need "
        f"d = {rod * 1e3:.1f} mm",
    )


@_check
def _check_max_working_pressure(ev: Evidence) -> Outcome:
    r = ev.r("sizing")
    ratio = paper.value("load_pressure_ratio")
    return (
        f"{_mpa(r['required_supply_pressure'])} (p_L / (2/3))",
        SELF,
        f"6.375 MPa = 4.25 MPa / (2/3) follows the printed inlet pressure; Table 1's cylinder "
        f"gives {_mpa(inlet_pressure_table1() / ratio)}",
    )


def _sweep_beyond(ev: Evidence, pressures: np.ndarray) -> np.ndarray:
    """The sweep's summed IAE at further supply pressures, simulated as the sweep did
    (its bench, controller, forces and durations from the artefact's provenance; no noise);
    :class:`Absent` when the artefact or its provenance cannot give the set-up.
    """
    if ev.sweep_path is None:
        raise Absent("the pressure-sweep artefact is not available")
    try:
        params = artefacts.provenance(ev.sweep_path, "pressure_sweep")["params"]
        bench = Bench.model_validate(params["bench"])
        ctrl = ControllerConfig.model_validate(params["controller"])
        sp = SweepParams.model_validate(params["stage"])
        plant = plant_params(bench)
    except (HydroError, KeyError, TypeError, ValueError) as exc:
        raise Absent(f"the sweep's set-up cannot be rebuilt ({exc})") from None
    ts = float(ctrl.sample_time)
    n_pre = int(round(sp.preload_time / ts))
    n = n_pre + max(2, int(round(sp.duration / ts)))
    forces = np.asarray(ev.array("forces"), float)
    cracking = nl.cracking_for_supply(plant, pressures) if sp.pressure_is == "supply" else pressures
    rows = np.column_stack([np.repeat(cracking, forces.size), np.tile(forces, pressures.size)])
    force = simulate_cells(rows, plant, pid_settings(ctrl), n_pre, n, float(sp.preload))
    force = force.reshape(pressures.size, forces.size, n)[:, :, n_pre:]
    iae = [error_measures(force[:, j], f, ts, sp.late_window)["iae"] for j, f in enumerate(forces)]
    return np.sum(iae, axis=0)


@_check
def _check_no_change_above_6375(ev: Evidence) -> Outcome:
    p, y = _sweep_iae(ev)
    edge = paper.value("no_change_above_pressure")
    below = np.nonzero(p <= edge * (1 + 1e-9))[0]
    above = np.nonzero(p > edge * (1 + 1e-9))[0]
    if below.size < 2:
        raise Absent("the sweep has fewer than two points up to 6.375 MPa")
    i0, i1 = below[0], below[-1]
    band = (y[i1] - y[i0]) / y[i0]
    top = float(p[i1])
    if above.size:
        hi, change, how = float(p[above[-1]]), (y[above[-1]] - y[i1]) / y[i1], "swept"
    else:
        # the simulator, swept further than the grid with the sweep's own set-up: the top
        # point again (noise-free, so only the pressure differs) and up to 1.5 x it
        further = np.array([top, 1.1 * top, 1.25 * top, 1.5 * top])
        try:
            y2 = _sweep_beyond(ev, further)
        except Absent as exc:
            raise Absent(
                f"the sweep stops at 6.375 MPa and {exc}: nothing beyond 6.375 MPa"
            ) from None
        hi, change, how = float(further[-1]), (y2[-1] - y2[0]) / y2[0], "simulated further"
    flat = abs(change) <= 0.1 * abs(band)
    return (
        f"summed IAE ({how}) {100 * change:+.1f} % from {_mpa(top)} to {_mpa(hi)}; "
        f"{100 * band:+.0f} % from {_mpa(p[i0])} to {_mpa(top)}",
        REPRODUCED if flat else DIFFERS,
        "'no change' read as a change above 6.375 MPa of at most a tenth of the change "
        "below it"
        + (
            "; the points above are simulated by the report with the sweep's own bench, "
            "controller and forces (noise-free)"
            if how != "swept"
            else ""
        ),
    )


@_check
def _check_changes_in_band(ev: Evidence) -> Outcome:
    p, y = _sweep_iae(ev)
    lo, hi = paper.value("max_inlet_pressure"), paper.value("max_working_pressure")
    inside = (p >= lo * 0.99) & (p <= hi * 1.01)
    if inside.sum() < 2:
        raise Absent("the sweep has fewer than two points in 4.25-6.375 MPa")
    v = _variation(y[inside])
    return (
        f"summed IAE varies by {100 * v:.0f} % over {_mpa(p[inside][0])}-{_mpa(p[inside][-1])}",
        REPRODUCED if v >= 0.1 else DIFFERS,
        "'obvious changes' read as a variation of 10 % or more",
    )


# --------------------------------------------------------------------------- sweep
@_check
def _check_fig2_grid(ev: Evidence) -> Outcome:
    p = ev.array("pressures")
    same = p.size == len(paper.value("sweep_pressures")) and np.allclose(
        np.sort(p), np.sort(paper.value("sweep_pressures")), rtol=1e-6
    )
    return (
        f"{p.size} points, {_mpa(p.min())}-{_mpa(p.max())}",
        UNTESTABLE,
        "a setting: this run sweeps "
        + ("the paper's 11 points" if same else "the manifest's grid, not the paper's"),
    )


@_check
def _check_fig2_no_effect_below_2kN(ev: Evidence) -> Outcome:
    forces, e = ev.array("forces"), ev.array("error/iae")
    small = np.nonzero(np.abs(forces) <= paper.value("no_effect_below_force") * (1 + 1e-9))[0]
    if small.size == 0:
        raise Absent("this sweep has no step force of 2 kN or less")
    top = int(np.argmax(np.abs(forces)))
    low = {int(j): _variation(e[:, j]) for j in small}
    ref = _variation(e[:, top])
    worst = max(low.values())
    text = ", ".join(f"{100 * v:.0f} % at {forces[j] / 1e3:g} kN" for j, v in low.items())
    return (
        f"IAE varies over the sweep by {text}, against {100 * ref:.0f} % at "
        f"{forces[top] / 1e3:g} kN",
        REPRODUCED if worst <= ref / 3 else DIFFERS,
        "'almost no effect' read as a variation at most a third of that at the largest force",
    )


@_check
def _check_fig2_worst_at_lowest_pressure(ev: Evidence) -> Outcome:
    forces, e = ev.array("forces"), ev.array("error/iae")
    p, bad = ev.array("pressures"), ev.array("unreachable").astype(bool)
    big = np.nonzero(np.abs(forces) > paper.value("no_effect_below_force"))[0]
    if big.size == 0:
        raise Absent("this sweep has no step force above 2 kN")
    lowest = int(np.argmin(p))
    n = sum(int(np.argmax(e[:, j]) == lowest) for j in big)
    cells = [f"{forces[j] / 1e3:g} kN at {_mpa(p[i])}" for i, j in np.argwhere(bad)]
    return (
        f"error largest at the lowest pressure for {n} of {big.size} forces above 2 kN; "
        f"unreachable (F > A_p p_s): {', '.join(cells) or 'none'}",
        REPRODUCED if n == big.size else DIFFERS,
        "at the lowest supply the loop is slowest and the largest steps exceed A_p p_s: "
        "the paper's 'insufficient system pressure'",
    )


@_check
def _check_fig3_optimum(ev: Evidence) -> Outcome:
    r = ev.r("pressure_sweep")
    v = r.get("optimum_verdict") or {}
    p_opt = r["optimal_pressure"]
    ok = v.get("verdict") == "supported" and abs(p_opt - 5.58e6) <= 0.05 * 5.58e6
    return (
        f"{_mpa(p_opt)} (degree-{r['degree']} fit of summed {r['criterion']}; "
        f"{v.get('verdict', '?')})",
        REPRODUCED if ok else DIFFERS,
        f"{v.get('reason', r.get('note', ''))}; the paper gives neither its sums, its error "
        "measure nor the fit degree",
    )


@_check
def _check_fig3_polynomial_minimum(ev: Evidence) -> Outcome:

    r = ev.r("pressure_sweep")
    p = np.asarray(ev.array("pressures"), float)
    late = np.asarray(r["summed_error"]["late_mean_abs"], float)
    parts = []
    for d in (2, 3):
        if d < p.size:
            f = fitted_minimum(p, late, d)
            v = judge_minimum(p, late, f["pressure"], 0.01 * float(np.max(late)))
            parts.append(f"degree-{d} minimum {_mpa(f['pressure'])} ({v.verdict})")
    flagged = [f"{d}: {f.get('minimum')}" for d, f in (r.get("fits") or {}).items()]
    return (
        f"late-window error {late[0]:.4g} N -> {late[-1]:.2g} N "
        f"({'monotone' if _monotone(late) else 'not monotone'}); "
        + "; ".join(parts)
        + f"; summed {r['criterion']} fits by degree: {', '.join(flagged)}",
        UNTESTABLE,
        "the paper publishes neither its 11 sums nor the degree, so its 5.58 MPa cannot be "
        "refitted; this run shows the pattern that makes such an optimum: data that fall "
        "monotonically, whose polynomial still has an interior minimum (flagged spurious)",
    )


def _monotone(y: np.ndarray) -> bool:
    d = np.diff(y)
    return bool(np.all(d <= 0) or np.all(d >= 0))


# --------------------------------------------------------------------------- model
@_check
def _check_optimum_vs_load_rule(ev: Evidence) -> Outcome:
    allowed = optimum_load_limit()
    printed = float(paper.value("max_inlet_pressure"))
    measured = DASH
    r = ev.results.get("pressure_sweep")
    if r and "load_pressure_check" in r:
        c = r["load_pressure_check"]
        measured = (
            f"this run: p_L {_mpa(c['p_L_max'])} against 2/3 x {_mpa(r['operating_pressure'])}"
            f" = {_mpa(c['limit'])} at the pressure it recommends"
        )
    return (
        measured,
        SELF,
        f"2/3 x 5.58 MPa = {_mpa(allowed)}, below the paper's own p_L = {_mpa(printed)} at "
        f"10 kN: its optimum breaks its design criterion, which asks for "
        f"{_mpa(printed / float(paper.value('load_pressure_ratio')))}",
    )


@_check
def _check_fig4_control_scheme(ev: Evidence) -> Outcome:
    return (
        DASH,
        UNTESTABLE,
        "a diagram; this run's loop is the same: controller, amplifier, servo valve, "
        "cylinder, force sensor in the feedback",
    )


@_check
def _check_eq1_4_valve_coefficients(ev: Evidence) -> Outcome:
    ratio, eq4 = valve_coefficient_ratio(6.375e6, 2.0e6, 1e-4)
    return (
        DASH,
        REPRODUCED if math.isclose(ratio, eq4, rel_tol=1e-12) else SELF,
        f"consistent: Eq. 2 / Eq. 3 = {ratio:.6g} = 2 (p_s - p_L)/x_v = {eq4:.6g} (at "
        "6.375 MPa, 2 MPa, 0.1 mm); the simulator's valve is the square-root orifice these "
        "linearise",
    )


@_check
def _check_eq5_7_cylinder(ev: Evidence) -> Outcome:
    r = ev.r("sizing")
    return (
        f"omega_h = {r['omega_h']:.4g} rad/s without, {r['omega_h_with_load_spring']:.4g} "
        "rad/s with the load spring",
        UNTESTABLE,
        "standard continuity and force balance; the simulator is built on them, so this run "
        "cannot test them (the identification row tests the structure they give)",
    )


@_check
def _check_eq8_cylinder_tf(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    conv = _conv(r)
    ours = r["fit_percent_final"]["validation"][conv]
    plain = r["fit_percent"]["plain_tf"]["validation"][conv]
    return (
        f"structured model (omega_m, omega_r, omega_h pair) validation fit {ours:.1f} %, "
        f"unstructured TF of the same orders {plain:.1f} %",
        SELF,
        "Eq. 8's gain K_sv/(A_p K_ce) is not a force per valve opening: with K_sv [m/A], A_p "
        "[m^2] and K_ce [m^3/(s Pa)] it is Pa s/(A m^4), where Eq. 7 gives the cylinder "
        "F/X_v = K_q A_p/K_ce [N/m]; and Eq. 12 multiplies K_sv (K_q/K_ce) A_p, which differs "
        "from Eq. 8's gain by the factor K_q A_p^2.  The structure (the poles and zeros) is "
        "the one this run fits",
    )


@_check
def _check_eq9_valve_gain(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    tau = float(r.get("valve_time_constant") or 0.0)
    w_h = float(r["model"]["omega_h"])
    if tau <= 0:
        return ("pure gain (valve time constant 0)", UNTESTABLE, "this run uses Eq. 9 as given")
    return (
        f"valve lag {tau * 1e3:.3g} ms: corner {1 / tau:.4g} rad/s = {1 / tau / w_h:.2g} x omega_h",
        UNTESTABLE,
        "the valve's dynamics are the bench's (here an assumption); a corner only "
        f"{1 / tau / w_h:.2g} x omega_h is not 'much larger' -- this run models the lag",
    )


@_check
def _check_eq10_sensor_gain(ev: Evidence) -> Outcome:
    r = ev.r("sizing")
    g0 = sensor_gain_with_g0()
    printed = paper.value("sensor_gain")
    return (
        f"{r['sensor_gain'] * 1e3:.4g} mV/N (the manifest's 10 kN range)",
        UNTESTABLE,
        f"a convention, not an error: Table 1's range is 1000 kg = "
        f"{paper.value('sensor_range') / 1e3:.4g} kN, which Eq. 10 reads as 10 000 N (g = 10 "
        f"m/s^2); with g = {paper.G0} it is {g0 * 1e3:.4g} mV/N ({_pct(g0, printed)}); this "
        "run takes the manifest's gain, equal to Eq. 10 by construction, so it cannot test it",
    )


@_check
def _check_eq11_amplifier_gain(ev: Evidence) -> Outcome:
    r = ev.r("sizing")
    k = paper.value("amplifier_max_current") / paper.value("amplifier_supply_voltage")
    return (
        f"{r['amplifier_gain'] * 1e3:.4g} mA/V (the manifest's)",
        UNTESTABLE,
        f"convention: 810 mA / 24 V = {k * 1e3:.4g} mA/V divides the maximum current by the "
        "amplifier's supply voltage, not by its input span (not given); this run takes the "
        "manifest's gain, equal by construction, so it cannot test it",
    )


@_check
def _check_eq12_13_system_model(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    return (
        f"this run's model is Eq. 12's structure ({r.get('structure', 'Eq. 13')}); identified "
        f"DC gain {r['dc_gain']:.4g}",
        UNTESTABLE,
        "this run builds its model from Eq. 12, so comparing its gain with Eq. 12's product "
        "compares a formula with itself and cannot fail; how well the structure fits the "
        "plant is the identification's validation fit and static-gain audit (the rows of "
        "Fig. 11 and Eq. 15)",
    )
