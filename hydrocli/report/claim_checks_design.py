"""The paper audit's checks of the design, the pressure sweep and the model (Fig. 1-4, Eq. 1-13).

Each ``_check_<key>`` registers itself in :data:`hydrocli.report.claims.CHECKS` under its
claim's key; :mod:`hydrocli.report.claims` imports this module so that
:func:`~hydrocli.report.claims.evaluate` sees every check.  Nothing here is public.
"""

from __future__ import annotations

import math

import numpy as np

from hydrocli import paper
from hydrocli.doe.optimum import judge_minimum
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
    sensor_gain_with_g0,
    valve_coefficient_ratio,
)
from hydrocli.stages.pressure_sweep.stage import fitted_minimum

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
    last = (y[i1] - y[below[-2]]) / y[below[-2]]
    if above.size == 0:
        return (
            f"summed IAE still falls at the top: {100 * last:+.1f} % from "
            f"{_mpa(p[below[-2]])} to {_mpa(p[i1])} ({100 * band:+.0f} % over the sweep); "
            "no point above 6.375 MPa",
            UNTESTABLE,
            "this sweep stops at 6.375 MPa and its error is still falling there, so the data "
            "show no plateau; a sweep beyond 6.375 MPa (up to the relief valve's rating) "
            "would settle whether the error stops changing",
        )
    j = above[-1]
    change = (y[j] - y[i1]) / y[i1]
    flat = abs(change) <= 0.1 * abs(band)
    return (
        f"summed IAE {100 * change:+.1f} % from {_mpa(p[i1])} to {_mpa(p[j])}, "
        f"{100 * band:+.0f} % from {_mpa(p[i0])} to {_mpa(p[i1])}",
        REPRODUCED if flat else DIFFERS,
        "'no change' read as a change above 6.375 MPa of at most a tenth of the change below it",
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
        REPRODUCED if ours >= plain - 5.0 else DIFFERS,
        "the structure is reproduced if it fits within 5 points of an unstructured model; "
        "its gain K_sv/(A_p K_ce) is not Eq. 12's K_sv K_q A_p/K_ce (they differ by the "
        "factor K_q A_p^2)",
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
        SELF,
        f"convention: Table 1's range is 1000 kg = {paper.value('sensor_range') / 1e3:.4g} kN; "
        f"Eq. 10 divides by 10 000 N (g = 10 m/s^2); with g = {paper.G0} it is "
        f"{g0 * 1e3:.4g} mV/N ({_pct(g0, printed)}); this run's value equals Eq. 10 by "
        "construction",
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
    m = r["model"]
    gain = m["K_a"] * m["K_sv"] * m["K_q"] / m["K_ce"] * m["A_p"] * m["K_fF"]
    ok = math.isclose(gain, r["dc_gain"], rel_tol=1e-3)
    return (
        f"K_a K_sv K_q/K_ce A_p K_fF = {gain:.4g} from this run's parameters; identified "
        f"DC gain {r['dc_gain']:.4g}",
        REPRODUCED if ok else DIFFERS,
        "Eq. 12's gain and structure are this run's model "
        f"({r.get('structure', 'Eq. 13')}): the gains multiply as printed",
    )
