"""The paper audit's checks of the orthogonal study, identification, control and bench.

Tables 2-4, Eq. 14-24 and Fig. 5-19.  Each ``_check_<key>`` registers itself in
:data:`hydrocli.report.claims.CHECKS` under its claim's key; :mod:`hydrocli.report.claims`
imports this module so that :func:`~hydrocli.report.claims.evaluate` sees every check.
Nothing here is public.
"""

from __future__ import annotations

import math

import numpy as np

from hydrocli import paper
from hydrocli.doe import arrays
from hydrocli.plant.params import GAIN_PARAMETERS
from hydrocli.report.claims import (
    DASH,
    DIFFERS,
    REPRODUCED,
    SELF,
    UNTESTABLE,
    Evidence,
    Outcome,
    _check,
    _conv,
    _pct,
    _within,
)
from hydrocli.report.paper_maths import (
    _table4_mismatches,
    bench_improvement_percent,
    eq14_dc_gain,
    eq14_omega_m,
    eq14_poles,
    eq15_dc_gain,
    eq15_omega_m,
    eq15_poles,
    eq16_hidden_range,
    improvement_percent,
    nyquist_over_omega_h,
    omega_r_window_ratio,
    table4_recomputed,
)

__all__: list[str] = []


# --------------------------------------------------------------------------- orthogonal
def _misprint_outcome(key: str, measured: str) -> Outcome:
    m = paper.misprint(key)
    return measured, SELF, m.reason


@_check
def _check_table2_levels(ev: Evidence) -> Outcome:
    r = ev.r("orthogonal")
    levels = r["factors"].get("omega_h", {}).get("levels")
    shown = ", ".join(f"{v:.4g}" for v in levels) if levels else "omega_h not a factor"
    return _misprint_outcome("table2_E_level4", f"omega_h levels {shown}")


@_check
def _check_table3_array(ev: Evidence) -> Outcome:

    r = ev.r("orthogonal")
    idx = np.array(
        [
            [sorted({x.levels[c] for x in paper.TABLE3}).index(run.levels[c]) for c in range(5)]
            for run in paper.TABLE3
        ]
    )
    orth = arrays.is_orthogonal(idx)
    smallest = arrays.smallest_fitting([4] * 5).name
    return (
        f"this run: {r['array']}, {r['runs']} runs",
        REPRODUCED if orth and smallest == paper.value("orthogonal_array") else SELF,
        f"Table 3's level columns are {'' if orth else 'not '}orthogonal, and the smallest "
        f"array for five 4-level factors is {smallest}",
    )


@_check
def _check_table3_D_levels(ev: Evidence) -> Outcome:
    return _misprint_outcome("table3_D_levels", DASH)


@_check
def _check_table4_recomputed(ev: Evidence) -> Outcome:
    bad = _table4_mismatches()
    return (
        DASH,
        SELF if bad else REPRODUCED,
        ("recomputed from Table 3: " + "; ".join(bad) + "; every other cell agrees")
        if bad
        else "every cell agrees with Table 3",
    )


@_check
def _check_table4_text_ranking(ev: Evidence) -> Outcome:
    r = ev.r("orthogonal")
    printed = sorted(paper.TABLE4, key=lambda n: -paper.TABLE4[n][2])
    recomputed = table4_recomputed()
    again = sorted(recomputed, key=lambda n: -recomputed[n][2])
    return (
        f"this run's ranking by {r['rank_by']}: {' > '.join(r['ranking'])}",
        SELF,
        f"Table 4's R ranks {' > '.join(printed)} (recomputed: {' > '.join(again)}): its two "
        f"largest are {printed[0]} and {printed[1]}, and omega_h has the smallest R, yet the "
        "text names the flow gain and omega_h",
    )


def _as_classes(names: list[str]) -> set[str]:
    """Gain-only parameters (Eq. 12's K_a K_sv K_q / K_ce A_p K_fF) count as one: the gain."""
    return {"static gain" if n in GAIN_PARAMETERS else n for n in names}


@_check
def _check_identified_parameters(ev: Evidence) -> Outcome:
    r = ev.r("orthogonal")
    sel = list(r["selected"])
    want = list(paper.value("identified_parameters"))
    skipped = r.get("not_selected_confounded") or []
    ours, theirs = _as_classes(sel), _as_classes(want)
    return (
        f"selected {', '.join(sel)}"
        + (f" ({', '.join(skipped)} skipped: confounded)" if skipped else ""),
        REPRODUCED if ours == theirs else DIFFERS,
        f"compared as classes ({', '.join(sorted(theirs))} for the paper's "
        f"{', '.join(want)}): K_sv, K_q and K_ce enter Eq. 12 only as the product "
        "K_sv K_q / K_ce, so the step response cannot tell one from another and the stage "
        f"selects at most one of them; this run ranks {' > '.join(r['ranking'])}",
    )


@_check
def _check_overshoot_as_index(ev: Evidence) -> Outcome:
    r = ev.r("orthogonal")
    return (
        f"ranked by {r['rank_by']}",
        UNTESTABLE,
        "a method choice: the paper does not show that overshoot measures model accuracy; "
        "this run ranks by it as the paper does",
    )


# --------------------------------------------------------------------------- identification
@_check
def _check_fig5_procedure(ev: Evidence) -> Outcome:
    return (
        DASH,
        UNTESTABLE,
        "a flowchart; this run follows it (orthogonal test, data, estimation, validation)",
    )


@_check
def _check_eq14_order(ev: Evidence) -> Outcome:
    num, den = paper.expand_eq14(paper.value("K_q"), paper.value("omega_r"))
    return (
        DASH,
        SELF,
        f"Eq. 14's denominator is of degree {len(den) - 1} in s and its numerator of degree "
        f"{len(num) - 1}: third order, not fifth",
    )


@_check
def _check_eq14_hydraulic_pair(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    a, b, _ = paper.EQ14_HYDRAULIC
    w_h = 1 / math.sqrt(a)
    xi = b * w_h / 2
    return (
        f"omega_h {r['model']['omega_h']:.4g} rad/s, xi_h {r['model']['xi_h']:.3g}",
        UNTESTABLE,
        f"Eq. 14 gives omega_h = sqrt(59536) = {w_h:.4g} rad/s, xi_h = 1.64e-3 x {w_h:.4g} / 2 "
        f"= {xi:.3g}; the paper manifest's load mass and damping were chosen to put this "
        "run's pair there, so agreement is by construction",
    )


@_check
def _check_eq14_omega_m(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    ours = r["model"]["omega_m"]
    return (
        f"omega_m {ours:.4g} rad/s",
        DIFFERS,
        f"Eq. 14's numerator 107.74 s^2 + 8.62e4 puts omega_m = sqrt(8.62e4/107.74) = "
        f"{eq14_omega_m():.4g} rad/s; this run's follows from its load spring and mass",
    )


def _coeffs(c: tuple[float, ...]) -> str:
    return ", ".join(f"{x:.3g}" for x in c)


@_check
def _check_eq15_expansion(ev: Evidence) -> Outcome:
    num14, den14 = paper.expand_eq14(paper.value("K_q"), paper.value("omega_r"))
    return (
        DASH,
        SELF,
        f"Eq. 14 at K_q = 3.78e-5, omega_r = 0.277 expands to numerator ({_coeffs(num14)}) "
        f"over ({_coeffs(den14)}); Eq. 15 prints ({_coeffs(paper.EQ15_NUMERATOR)}) over "
        f"({_coeffs(paper.EQ15_DENOMINATOR)}): the s coefficient would be "
        f"1.64e-3 + 1/0.277 = {den14[2]:.3g}, not 1.64e-3; Eq. 15's zeros put omega_m at "
        f"{eq15_omega_m():.3g} rad/s, Eq. 14's at {eq14_omega_m():.3g}",
    )


def _poles(p: np.ndarray) -> str:
    def one(z: complex) -> str:
        if abs(z.imag) < 1e-9 * max(1.0, abs(z)):
            return f"{z.real:.3g}"
        return f"{z.real:.3g}{z.imag:+.3g}j"

    return ", ".join(one(z) for z in p if z.imag >= -1e-12 * max(1.0, abs(z)))


@_check
def _check_eq15_poles(ev: Evidence) -> Outcome:
    r = ev.results.get("identify") or {}
    poles = ((r.get("model") or {}).get("omega_r"),)
    measured = f"this run's real pole -{poles[0]:.3g} rad/s" if poles[0] else DASH
    return (
        measured,
        SELF,
        f"poles of Eq. 15 as printed: {_poles(eq15_poles())} (and conjugates); of Eq. 14's "
        f"own structure at omega_r = 0.277: {_poles(eq14_poles())} rad/s",
    )


@_check
def _check_eq15_dc_gain(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    ours = r["dc_gain"]
    lin = ((r.get("audit") or {}).get("dc_gain") or {}).get("linearisation")
    rejected = any(
        c.get("name") == "dc_gain_factor" and not c.get("passed") for c in r.get("checks") or []
    )
    if rejected and isinstance(lin, int | float):
        return (
            f"the simulator's linearisation {lin:.3g} ({_pct(lin, eq15_dc_gain())}); the "
            f"identified {ours:.3g} is rejected by this run's audit",
            _within(lin, eq15_dc_gain(), 0.05),
            "compared with the simulator's static gain, the truth of a simulated run: the "
            "identified gain fails the dc_gain_factor check (the record is too short to see "
            f"it), so comparing it would test the record, not Eq. 15; Eq. 15's 3.26 agrees "
            f"with Eq. 14's K_q x 8.62e4 = {eq14_dc_gain():.4g}",
        )
    return (
        f"identified DC gain {ours:.3g} ({_pct(ours, eq15_dc_gain())})",
        _within(ours, eq15_dc_gain(), 0.05),
        f"Eq. 15's 3.26 agrees with Eq. 14's K_q x 8.62e4 = {eq14_dc_gain():.4g}; this run's "
        "is K_a K_sv K_q A_p K_fF / K_ce of its own bench",
    )


@_check
def _check_fig6_8_data(ev: Evidence) -> Outcome:
    r = ev.r("datagen")
    x = r.get("excitation") or {}
    return (
        f"{x.get('n_steps', '?')} random steps in {r['duration']:g} s, "
        f"{x.get('low', 0) / 1e3:g}-{x.get('high', 0) / 1e3:g} kN, "
        f"sampled at {r['sample_time']:g} s",
        UNTESTABLE,
        "settings: the manifest's choice (the paper manifest takes the paper's)",
    )


def _fit_outcome(ev: Evidence, value: float, ref_key: str, what: str) -> Outcome:
    ref = paper.value(ref_key)
    return (
        f"{value:.1f} % ({what})",
        _within(value, ref, 0.1),
        "fit = 100 (1 - |y - y_hat| / |y - mean y|); paper: AMESim data, initial-state "
        "convention not stated; within 10 % counts as reproduced",
    )


@_check
def _check_sampling_nyquist(ev: Evidence) -> Outcome:
    ratio = nyquist_over_omega_h()
    measured = DASH
    r = ev.results.get("datagen")
    if r and "sample_time" in r:
        measured = f"this run: sample time {r['sample_time'] * 1e3:.3g} ms"
    return (
        measured,
        SELF,
        f"at 0.01 s the Nyquist frequency is {math.pi / 0.01:.4g} rad/s, only {ratio:.2f} x "
        "the omega_h = 244 rad/s the paper identifies: the hydraulic resonance sits at 0.78 of "
        "Nyquist, where the sampled response is strongly warped and a few samples span a "
        "period (5 x crossover is the usual minimum)",
    )


@_check
def _check_fig9_fit(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    v = r["fit_percent"]["raw_oe_nls"]["raw_full"][_conv(r)]
    return _fit_outcome(ev, v, "fit_before_percent", "whole record, no preprocessing")


@_check
def _check_fig10_windows(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    pre = r["preprocessing"]
    e, v = pre["estimation"], pre["validation"]
    return (
        f"estimation {e['start_s']:g}-{e['stop_s']:g} s, validation {v['start_s']:g}-"
        f"{v['stop_s']:g} s",
        UNTESTABLE,
        "settings: the manifest's choice",
    )


@_check
def _check_fig11_fit(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    v = r["fit_percent_final"]["validation"][_conv(r)]
    return _fit_outcome(ev, v, "fit_after_percent", "validation window")


@_check
def _check_fig11_parameters(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    pars = ", ".join(f"{k} = {v:.3g}" for k, v in r["parameters"].items())
    return (
        pars,
        UNTESTABLE,
        "units unstated: the paper's K_q multiplies its own normalised numerator, and its "
        "'stiffness damping ratio' 0.277 enters Eq. 14 as a pole frequency s/omega_r",
    )


@_check
def _check_accurate_model(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    v = r["fit_percent_final"]["validation"][_conv(r)]
    limit = next(
        (c["limit"] for c in r.get("checks") or [] if c.get("name") == "validation_fit"), 70.0
    )
    return (
        f"validation fit {v:.1f} %",
        REPRODUCED if v >= limit else DIFFERS,
        f"'accurate' read as the identify stage's own trust threshold, a validation fit of "
        f"{limit:g} % or more (the paper: 78.4 %)",
    )


@_check
def _check_omega_r_window(ev: Evidence) -> Outcome:
    tau, ratio = omega_r_window_ratio()
    measured = DASH
    r = ev.results.get("identify")
    rec = ((r or {}).get("audit") or {}).get("record") or {}
    if rec:
        measured = (
            f"this run: estimation window {rec['estimation_window']:.3g} s, slowest time "
            f"constant {rec['slowest_time_constant']:.3g} s"
        )
    return (
        measured,
        SELF,
        f"omega_r = 0.277 rad/s is a time constant of {tau:.3g} s; the paper estimates it "
        f"from a 5 s window, {ratio:.2f} time constants: a step in it has not settled "
        f"({100 * math.exp(-ratio):.0f} % still to go), so the window cannot pin the pole or "
        "the static gain it sets (about 5 time constants, 18 s, would)",
    )


# --------------------------------------------------------------------------- control
def _first(r: dict) -> str:
    return str(r["scenario_order"][0])


def _step(r: dict, ctrl: str) -> dict:
    segs = r["metrics"][_first(r)][ctrl]
    return segs.get("step") or next(iter(segs.values()))


@_check
def _check_fig12_pid(ev: Evidence) -> Outcome:
    r = ev.r("tune")
    s = _step(r, "pid")
    return (
        f"settling {s['settling_time_2']:.3g} s (2 %), overshoot {s['overshoot']:.3g} %",
        _within(s["settling_time_2"], paper.value("pid_settling_time"), 0.15),
        "same per-sample gains on this run's identified model; the paper's sample time and "
        "settling band are not stated",
    )


@_check
def _check_fig13_scheme(ev: Evidence) -> Outcome:
    ev.r("tune")
    return (
        "inputs u_i, u_f, u_g, u(k-1)",
        UNTESTABLE,
        "a diagram; this run's BP-PID takes the same four inputs",
    )


@_check
def _check_eq16_hidden_neurons(ev: Evidence) -> Outcome:
    n_in, n_out = paper.value("bppid_inputs"), paper.value("bppid_outputs")
    rng = eq16_hidden_range(n_in, n_out)
    lo, hi = rng["printed"]
    clo, chi = rng["common"]
    hidden = paper.value("bppid_hidden")
    return (
        DASH,
        SELF if not lo <= hidden <= math.ceil(hi) else REPRODUCED,
        f"as printed, sqrt({n_in} + {n_out} + (1~10)) = {lo:.2f}-{hi:.2f}, which does not "
        f"admit {hidden}; the usual form sqrt(S + S_2) + (1~10) = {clo:.2f}-{chi:.2f} does",
    )


@_check
def _check_eq17_18_activations(ev: Evidence) -> Outcome:
    return (
        "tanh hidden, logistic output",
        UNTESTABLE,
        "definitions; this run's BP-PID uses them",
    )


@_check
def _check_eq19_pid_law(ev: Evidence) -> Outcome:
    return (
        "incremental PID, per-sample gains",
        UNTESTABLE,
        "a definition; this run's PID is this incremental form (so Kp, Ki, Kd are "
        "per-sample gains at a sample time the paper does not give)",
    )


@_check
def _check_eq20_24_learning(ev: Evidence) -> Outcome:
    return (
        DASH,
        UNTESTABLE,
        "definitions; Eq. 23-24 leave the plant sensitivity dW/du and the learning rate "
        "open, so the network's trajectory cannot be reproduced",
    )


@_check
def _check_eq22_supervised(ev: Evidence) -> Outcome:
    return (
        DASH,
        SELF,
        "Eq. 22's error E = 1/2 sum (t_z - W_z)^2 compares the network's outputs (Kp, Ki, Kd) "
        "with target values t_z: supervised learning, which needs the optimal gains known "
        "beforehand; the paper never says where t_z comes from, yet calls the controller "
        "self-learning and adaptive.  Online self-tuning needs the tracking error propagated "
        "through the plant (Eq. 23's dW/du(k) hints at it, without the plant Jacobian); this "
        "run implements that form",
    )


@_check
def _check_fig15_gains(ev: Evidence) -> Outcome:
    r = ev.r("tune")
    ours = r["controllers"]["bppid"]["final_gains"]
    theirs = paper.value("bppid_final_gains")
    ok = all(abs(a - b) <= 0.15 * b for a, b in zip(ours, theirs, strict=True))
    return (
        "Kp, Ki, Kd = " + ", ".join(f"{g:.3g}" for g in ours),
        REPRODUCED if ok else DIFFERS,
        "the paper gives neither the initial weights, learning rate, gain ranges nor its "
        "sample time",
    )


@_check
def _check_fig16_settling(ev: Evidence) -> Outcome:
    r = ev.r("tune")
    s = _step(r, "bppid")["settling_time_2"]
    return (
        f"{s:.3g} s (2 %)",
        _within(s, paper.value("bppid_settling_time"), 0.15),
        "online learning from seeded weights on this run's model",
    )


@_check
def _check_fig16_overshoot(ev: Evidence) -> Outcome:
    r = ev.r("tune")
    pid, bp = _step(r, "pid")["overshoot"], _step(r, "bppid")["overshoot"]
    cut = (pid - bp) / pid if pid > 0 else 0.0
    return (
        f"overshoot PID {pid:.3g} %, BP-PID {bp:.3g} % ({100 * cut:.0f} % lower)",
        REPRODUCED if cut < 1 / 3 else DIFFERS,
        "'not significantly reduced' read as less than a third lower",
    )


@_check
def _check_fig16_shortened(ev: Evidence) -> Outcome:
    t_pid, t_bp = paper.value("pid_settling_time"), paper.value("bppid_settling_time")
    r = ev.results.get("tune")
    measured = DASH
    if r:
        d = _step(r, "pid")["settling_time_2"] - _step(r, "bppid")["settling_time_2"]
        measured = f"this run: {d:.3g} s shorter"
    return (
        measured,
        SELF,
        f"{t_pid:g} s - {t_bp:g} s = {t_pid - t_bp:.2f} s, not "
        f"{paper.value('bppid_settling_reduction'):g} s",
    )


@_check
def _check_improvement_96(ev: Evidence) -> Outcome:
    r = ev.results.get("tune")
    measured = DASH
    if r:
        pid, bp = _step(r, "pid")["settling_time_2"], _step(r, "bppid")["settling_time_2"]
        measured = f"this run: {100 * (pid - bp) / pid:.0f} %"
    return (
        measured,
        SELF,
        f"(0.9 - 0.02) / 0.9 = {improvement_percent():.1f} %, not 96 %",
    )


@_check
def _check_adaptive_control(ev: Evidence) -> Outcome:
    r = ev.r("tune")
    learn = r["bppid_learning"]
    key = "plant_change" if "plant_change" in learn else next(iter(learn))
    gain = learn[key]["improvement_percent"]
    return (
        f"{key}: learning lowers the IAE by {gain:.3g} % against the same network frozen",
        REPRODUCED if gain > 0 else DIFFERS,
        "adaptation read as online learning doing better than the same network with "
        "learning off when the plant changes; "
        + str((r.get("robustness") or {}).get("verdict", "")),
    )


# --------------------------------------------------------------------------- experiment
@_check
def _check_fig17_bench(ev: Evidence) -> Outcome:
    r = ev.r("bench")
    return (
        f"target: {r.get('target', '?')}",
        UNTESTABLE,
        "a photograph; this run's bench is " + str(r.get("identity", "its target")),
    )


def _bench(r: dict, ctrl: str) -> dict:
    return r["controllers"][ctrl]["step"]


@_check
def _check_fig18_pid(ev: Evidence) -> Outcome:
    r = ev.r("bench")
    s = _bench(r, "pid")
    return (
        f"settling {s['settling_time_2']:.3g} s (2 %), overshoot {s['overshoot']:.3g} %",
        _within(s["settling_time_2"], paper.value("bench_pid_settling_time"), 0.15),
        "this run's bench is the simulator or a DAQ; the paper's settling criterion is not stated",
    )


@_check
def _check_fig18_bppid(ev: Evidence) -> Outcome:
    r = ev.r("bench")
    s, pid = _bench(r, "bppid"), _bench(r, "pid")
    lower = s["overshoot"] < pid["overshoot"]
    return (
        f"settling {s['settling_time_2']:.3g} s, overshoot {s['overshoot']:.3g} % (PID "
        f"{pid['overshoot']:.3g} %)",
        _within(s["settling_time_2"], paper.value("bench_bppid_settling_time"), 0.15),
        "overshoot " + ("lower than PID's, as the paper says" if lower else "not lower than PID's"),
    )


@_check
def _check_bench_improvement(ev: Evidence) -> Outcome:
    printed = bench_improvement_percent()
    measured = DASH
    r = ev.results.get("bench")
    if r:
        pid, bp = _bench(r, "pid")["settling_time_2"], _bench(r, "bppid")["settling_time_2"]
        measured = f"this run's bench: {100 * (pid - bp) / pid:.0f} %"
    return (
        measured,
        SELF,
        f"the paper's own bench improves 0.8 s -> 0.4 s, {printed:.0f} %; the abstract's "
        f"96 % is from simulation (0.9 s -> 0.02 s, itself {improvement_percent():.1f} %), "
        "not what the experiment showed",
    )


@_check
def _check_fig19_reference(ev: Evidence) -> Outcome:
    return (
        DASH,
        SELF,
        "the text cites Figure 19, but the paper's last figure is Fig. 18, whose caption "
        "covers both controllers",
    )
