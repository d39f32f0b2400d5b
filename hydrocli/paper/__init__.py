"""The paper, as data: every number it reports, where it reports it, and its known misprints.

Fang, Wang & Zhang, "Design and Control System Research of Hydraulic Pressure Test Bench"
(J. Chinese Soc. Mech. Eng., 2024).  hydrocli reproduces the study on any bench; the paper is
one reference a manifest may ask to be compared with (``reference: paper``).  Its numbers live
here and nowhere else: no stage reads this module (a test enforces it), only :mod:`hydrocli.report`
does, and only for a manifest that asks for the comparison.

Values are in SI (``unit`` names the SI unit; ``""`` for a number the paper gives without a
unit, or a dimensionless one); ``where`` is the place in the paper (table, figure, equation or
section); ``note`` says how the paper states it when that matters.  Misprints are recorded
beside the value as printed, with the corrected value and how it was obtained -- computed here
from the paper's own numbers where possible, not typed in.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from hydrocli.paper.tables import (
    EQ14_HYDRAULIC,
    EQ14_NUMERATOR,
    EQ15_DENOMINATOR,
    EQ15_NUMERATOR,
    FACTOR_LETTERS,
    G0,
    REFERENCES,
    STAGE_SECTIONS,
    TABLE2,
    TABLE3,
    TABLE4,
    Reference,
    Run,
    reference,
    value,
)

__all__ = [
    "Reference",
    "Misprint",
    "Claim",
    "Run",
    "REFERENCES",
    "MISPRINTS",
    "CLAIMS",
    "TABLE2",
    "TABLE3",
    "TABLE4",
    "FACTOR_LETTERS",
    "STAGE_SECTIONS",
    "reference",
    "value",
    "misprint",
    "claim",
    "range_analysis",
    "expand_eq14",
    "implied_rod",
    "annulus_area",
]


@dataclass(frozen=True)
class Misprint:
    """A number the paper prints that its own other numbers contradict.

    Attributes
    ----------
    key : str
        Unique name.
    where : str
        Place of the printed value.
    printed : Any
        The value as printed (SI where it has a unit).
    corrected : Any
        The value the paper's own data support (computed where possible).
    unit : str
        SI unit of ``printed`` and ``corrected``.
    reason : str
        What contradicts the printed value, and how ``corrected`` was obtained.
    kind : str
        ``"misprint"`` (a typo the paper's other numbers correct), ``"inconsistency"`` (two
        of its statements disagree) or ``"convention"`` (a questionable convention; then
        ``corrected`` is ``None`` when the paper does not give what a correction needs).
    """

    key: str
    where: str
    printed: Any
    corrected: Any
    unit: str
    reason: str
    kind: str = "misprint"


@dataclass(frozen=True)
class Claim:
    """One statement of the paper -- a number or a sentence -- that the audit checks.

    Attributes
    ----------
    key : str
        Unique name; also the name of the check in :mod:`hydrocli.report.claims` that
        evaluates it (``check`` when several claims share one).
    where : str
        Place in the paper (equation, table, figure, section).
    quote : str
        The claim as the paper states it, quoted briefly (ellipses mark cuts).
    check : str
        The check that evaluates it (default: ``key``).
    """

    key: str
    where: str
    quote: str
    check: str = ""

    @property
    def check_name(self) -> str:
        """The name of the check that evaluates this claim."""
        return self.check or self.key


# --------------------------------------------------------------------------- helpers
def annulus_area(bore: float, rod: float) -> float:
    """Annulus (effective) area pi/4 (D^2 - d^2) [m^2] of a cylinder.

    Parameters
    ----------
    bore, rod : float
        Piston and rod diameter [m].
    """
    return math.pi / 4.0 * (bore**2 - rod**2)


def implied_rod(bore: float, load: float, pressure: float) -> float:
    """Rod diameter ``sqrt(D^2 - 4 F / (pi p))`` [m] at which ``load`` needs ``pressure``;
    0 when even a rodless piston needs more than ``pressure``.

    Parameters
    ----------
    bore : float
        Piston diameter D [m].
    load : float
        Force F [N].
    pressure : float
        Load pressure p [Pa].
    """
    return math.sqrt(max(bore**2 - 4.0 * load / (math.pi * pressure), 0.0))


def _polymul(a: Sequence[float], b: Sequence[float]) -> tuple[float, ...]:
    """Product of two polynomials given highest power first."""
    out = [0.0] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            out[i + j] += x * y
    return tuple(out)


def expand_eq14(K_q: float, omega_r: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Eq. 14's structure with given K_q and omega_r, as a ratio of polynomials.

    Parameters
    ----------
    K_q, omega_r : float
        The two identified parameters in the paper's (unstated) units.

    Returns
    -------
    num, den : tuple of float
        Coefficients, highest power of s first:
        ``K_q (107.74 s^2 + 8.62e4) / ((s/omega_r + 1)(s^2/59536 + 1.64e-3 s + 1))``.
    """
    num = tuple(K_q * c for c in EQ14_NUMERATOR)
    den = _polymul((1.0 / omega_r, 1.0), EQ14_HYDRAULIC)
    return num, den


def range_analysis(
    runs: Sequence[Run], column: int
) -> tuple[list[float], list[float], list[float], float]:
    """Range analysis of one factor of Table 3: levels, K, k and R of the overshoot.

    Parameters
    ----------
    runs : sequence of Run
        Table 3's rows.
    column : int
        Factor column, 0-4 (A-E).

    Returns
    -------
    levels, K, k, R
        Distinct printed levels (sorted), sum and mean of the overshoot at each, and the range
        R = max k - min k.
    """
    levels = sorted({r.levels[column] for r in runs})
    K = [sum(r.overshoot for r in runs if r.levels[column] == lv) for lv in levels]
    k = [
        s / sum(1 for r in runs if r.levels[column] == lv) for s, lv in zip(K, levels, strict=True)
    ]
    return levels, K, k, max(k) - min(k)


# --------------------------------------------------------------------------- misprints
def _table4_c() -> tuple[float, float, float]:
    _, K, k, R = range_analysis(TABLE3, 2)
    return round(K[0], 6), round(k[0], 6), round(R, 6)


def _eq14_at_identified() -> tuple[tuple[float, ...], tuple[float, ...]]:
    return expand_eq14(value("K_q"), value("omega_r"))


def _misprints() -> dict[str, Misprint]:
    """Every known misprint, its correction computed from the paper's own numbers."""
    # Over 80 lines because it is a data table, not logic: one entry per misprint, in a
    # function only so that the corrections are computed from the paper's values, not typed
    # in.  Splitting it would scatter one table over several functions.
    load, bore, rod = value("max_load"), value("bore"), value("rod")
    p_table1 = load / annulus_area(bore, rod)
    t_pid, t_bp = value("pid_settling_time"), value("bppid_settling_time")
    num14, den14 = _eq14_at_identified()
    items = (
        Misprint(
            "table2_E_level4",
            "Table 2",
            30.0,
            304.0,
            "",
            "E (omega_h) level 4 printed '30'; the levels step by 30 (214, 244, 274) and "
            "Table 3 uses 304",
        ),
        Misprint(
            "table3_D_levels",
            "Table 3",
            (0.186, 0.286, 0.386, 0.486),
            TABLE2["omega_r"],
            "",
            "Table 3's D (omega_r) levels are Table 2's with two digits swapped "
            "(0.168 -> 0.186 ...); Table 2's are taken (the range analysis does not depend "
            "on the level values)",
        ),
        Misprint(
            "table4_column_C",
            "Table 4",
            (TABLE4["K_ce"][0][0], TABLE4["K_ce"][1][0], TABLE4["K_ce"][2]),
            _table4_c(),
            "",
            "column C (K1, k1, R) recomputed from Table 3's 16 runs; the other columns agree "
            "with Table 3",
        ),
        Misprint(
            "max_inlet_pressure",
            "Hydraulic control system design, text",
            value("max_inlet_pressure"),
            p_table1,
            "Pa",
            f"10 kN on Table 1's D = 63 mm, d = 35 mm gives {p_table1 / 1e6:.2f} MPa; "
            f"4.25 MPa needs d = {implied_rod(bore, load, 4.25e6) * 1e3:.1f} mm "
            "(and 6.375 MPa = 1.5 x 4.25 MPa follows the printed value)",
            kind="inconsistency",
        ),
        Misprint(
            "improvement_percent",
            "Abstract; Conclusion",
            value("improvement_percent"),
            100.0 * (t_pid - t_bp) / t_pid,
            "%",
            "(0.9 - 0.02) / 0.9 from its own settling times; its text's '0.75 s shorter' is "
            f"{t_pid - t_bp:.2f} s by the same numbers",
            kind="inconsistency",
        ),
        Misprint(
            "eq15",
            "Eq. 15",
            (EQ15_NUMERATOR, EQ15_DENOMINATOR),
            (num14, den14),
            "",
            "Eq. 15 is not Eq. 14 expanded with K_q = 3.78e-5, omega_r = 0.277: the s "
            f"coefficient of the denominator would be {den14[2]:.3g}, not 1.64e-3, and the "
            f"s^2 coefficient of the numerator {num14[0]:.3g}, not 5.92e-2 (the DC gains "
            f"agree: {num14[-1]:.3g} vs 3.26)",
            kind="inconsistency",
        ),
        Misprint(
            "amplifier_gain_convention",
            "Eq. 11",
            value("amplifier_gain"),
            None,
            "A/V",
            "K_a = 810 mA / 24 V divides the maximum current by the amplifier's supply "
            "voltage, not by its input span (not stated); the true gain is unknown",
            kind="convention",
        ),
        Misprint(
            "sensor_gain_convention",
            "Eq. 10",
            value("sensor_gain"),
            value("sensor_output_range") / value("sensor_range"),
            "V/N",
            "Eq. 10 reads Table 1's 1000 kg range as 10000 N (g = 10 m/s^2); with "
            f"g = {G0} m/s^2 the gain is 10 V / {value('sensor_range'):.0f} N",
            kind="convention",
        ),
        Misprint(
            "identified_parameters_text",
            "text after Table 4",
            ("K_q", "omega_h"),
            ("K_q", "omega_r"),
            "",
            "the text names the flow gain and omega_h, to which Table 4 gives the smallest "
            "R; Table 4's two largest R, the abstract, the conclusion and Eq. 14 give K_q "
            "and omega_r",
            kind="inconsistency",
        ),
    )
    return {m.key: m for m in items}


#: The paper's known misprints and convention slips, by key.
MISPRINTS: dict[str, Misprint] = _misprints()


def misprint(key: str) -> Misprint:
    """The misprint ``key`` of :data:`MISPRINTS`.

    Parameters
    ----------
    key : str
        A key of :data:`MISPRINTS`.

    Raises
    ------
    KeyError
        If there is no such misprint (the message names the key).
    """
    try:
        return MISPRINTS[key]
    except KeyError:
        raise KeyError(f"no known misprint {key!r}") from None


# --------------------------------------------------------------------------- claims
def _claims(*items: Claim) -> tuple[Claim, ...]:
    keys = [c.key for c in items]
    dup = {k for k in keys if keys.count(k) > 1}
    if dup:
        raise ValueError(f"duplicate paper claims {sorted(dup)}")
    return items


#: Every claim of the paper the audit checks, in the paper's order: each numbered equation,
#: table and figure, and the sentences of the abstract and the conclusion.
CLAIMS: tuple[Claim, ...] = _claims(
    # --- design
    Claim(
        "design_requirements",
        "Hydraulic control system design, text",
        "rated pressure ... 6MPa, the maximum load is 10KN, ... stroke ... 100mm",
    ),
    Claim("fig1_circuit", "Fig. 1", "hydraulic control system schematic diagram"),
    Claim(
        "table1_components",
        "Table 1; Conclusion",
        "After calculating the selection of each component ... (Table 1); 'the calculation "
        "and selection of hydraulic components were completed'",
    ),
    Claim("load_pressure_rule", "Hydraulic control system design, text", "P_L <= 2/3 P_s"),
    Claim(
        "max_inlet_pressure",
        "Hydraulic control system design, text",
        "the maximum pressure of the hydraulic cylinder inlet is 4.25MPa",
    ),
    Claim(
        "max_working_pressure",
        "Hydraulic control system design, text",
        "So the maximum working pressure of the hydraulic control system is 6.375MPa",
    ),
    Claim(
        "no_change_above_6375",
        "Hydraulic control system design, text",
        "When Ps>6.375MPa, the simulation data ... have no change",
    ),
    Claim(
        "changes_in_band",
        "Hydraulic control system design, text",
        "When P_s is 4.25~6.375MPa, the relevant performance ... shows obvious changes",
    ),
    # --- pressure sweep (Figs 2-3)
    Claim(
        "fig2_grid",
        "Fig. 2, text",
        "4.25MPa~6.4MPa is divided into 11 points (4.246, ..., 6.375)",
    ),
    Claim(
        "fig2_no_effect_below_2kN",
        "Fig. 2, text",
        "the system input force is below 2000N, and the relief valve operating pressure has "
        "almost no effect",
    ),
    Claim(
        "fig2_worst_at_lowest_pressure",
        "Fig. 2, text",
        "2000~10000N ... the error ... shows obvious fluctuation. It is most obvious ... at "
        "4.25MPa ... insufficient system pressure",
    ),
    Claim(
        "fig3_optimum",
        "Fig. 3, text; Abstract; Conclusion",
        "the relief valve pressure is 5.58 MPa when the system input and output are minimal",
    ),
    Claim(
        "fig3_polynomial_minimum",
        "Fig. 3, text",
        "11 points for curve fitting using 'Polynomial' ... minimum ... 5.58MPa",
    ),
    Claim(
        "optimum_vs_load_rule",
        "Conclusion; Hydraulic control system design, text",
        "the optimal working pressure ... 5.58MPa; ... the design criterion P_L <= 2/3 P_s",
    ),
    # --- modelling (Eq. 1-13, Figs 4-5)
    Claim("fig4_control_scheme", "Fig. 4", "control scheme diagram of electro-hydraulic servo"),
    Claim(
        "eq1_4_valve_coefficients",
        "Eq. 1-4",
        "q_L = K_q x_v - K_c p_L ... K_p = 2(p_s - p_L)/x_v = K_q/K_c",
    ),
    Claim(
        "eq5_7_cylinder",
        "Eq. 5-7",
        "continuity q_L = A_p dx_p/dt + C_tp p_L + V_t/(4 beta_e) dp_L/dt; force balance",
    ),
    Claim(
        "eq8_cylinder_tf",
        "Eq. 8",
        "G_h(s) = K_sv/(A_p K_ce) (s^2/w_m^2 + 1) / ((s/w_r + 1)(s^2/w_h^2 + 2 xi_h/w_h s + 1))",
    ),
    Claim("eq9_valve_gain", "Eq. 9", "the servo valve is directly regarded as a proportional link"),
    Claim("eq10_sensor_gain", "Eq. 10; Table 1", "K_fF = 10V / 10000N = 1e-3 V/N (0~1000kg)"),
    Claim("eq11_amplifier_gain", "Eq. 11", "K_a = 810mA / 24V = 33.75mA/V"),
    Claim(
        "eq12_13_system_model",
        "Eq. 12-13",
        "G(s) = K_a K_sv K_q/K_ce A_p K_fF (s^2/w_m^2 + 1) / ((s/w_r + 1)(...))",
    ),
    # --- orthogonal test (Tables 2-4)
    Claim(
        "table2_levels",
        "Table 2",
        "five factors and four levels (E: 214, 244, 274, 30)",
    ),
    Claim(
        "table3_array",
        "Table 3, text",
        "this test is a five-factor four-level test, so L16(4^5) is the most appropriate",
    ),
    Claim("table3_D_levels", "Table 3", "D (Wr) 0.186, 0.286, 0.386, 0.486"),
    Claim("table4_recomputed", "Table 4", "extreme variance analysis (K, k, R) of Table 3"),
    Claim(
        "table4_text_ranking",
        "text after Table 4",
        "flow gain coefficient and hydraulic cylinder intrinsic frequency have the greatest "
        "influence",
    ),
    Claim(
        "identified_parameters",
        "Abstract; Conclusion",
        "flow gain coefficient and stiffness damping ratio as the important parameters to be "
        "identified",
    ),
    Claim(
        "overshoot_as_index",
        "Abstract; Conclusion",
        "take the system response overshooting amount as the evaluation index",
    ),
    # --- identification (Eq. 14-15, Figs 5-11)
    Claim("fig5_procedure", "Fig. 5", "flowchart for model parameter identification"),
    Claim(
        "eq14_order",
        "Eq. 14, text",
        "a fifth-order, two-unknown parameter transfer function",
    ),
    Claim("eq14_hydraulic_pair", "Eq. 14", "(1/59536 s^2 + 1.64e-3 s + 1)"),
    Claim("eq14_omega_m", "Eq. 14", "K_q (107.74 s^2 + 8.62e4)"),
    Claim(
        "eq15_expansion",
        "Eq. 15",
        "G(s) = (5.92e-2 s^2 + 3.26) / (6.02e-5 s^3 + 5.92e-2 s^2 + 1.64e-3 s + 1)",
    ),
    Claim("eq15_poles", "Eq. 15 vs Eq. 14", "Eq. 15 is Eq. 14 with Kq = 3.78e-5, Wr = 0.277"),
    Claim("eq15_dc_gain", "Eq. 15", "DC gain 3.26 (numerator constant over denominator's)"),
    Claim(
        "fig6_8_data",
        "Figs 6-8, text",
        "1002 groups of step signals ... in 10s ... 0 to 10000 ... sampling time ... 0.01",
    ),
    Claim(
        "sampling_nyquist",
        "Fig. 8, text; Eq. 14",
        "The sampling time is set to 0.01 ...; (s^2/59536 + ...): omega_h = 244 rad/s",
    ),
    Claim("fig9_fit", "Fig. 9, text", "the fit is not satisfactory, only 45.7%"),
    Claim(
        "fig10_windows",
        "Fig. 10, text",
        "the first 5s for model identification, and the last 5s for data validation",
    ),
    Claim("fig11_fit", "Fig. 11, text", "The fit ... is 78.4%, which is a significant improvement"),
    Claim(
        "fig11_parameters",
        "Fig. 11, text",
        "Kq-flow gain coefficient is 3.78e-5 and the Wr-stiffness damping ratio is 0.277",
    ),
    Claim(
        "omega_r_window",
        "Fig. 10-11, text",
        "the first 5s for model identification ...; the Wr ... is 0.277",
    ),
    Claim(
        "accurate_model",
        "Abstract; Conclusion",
        "use least squares to identify the parameters to obtain an accurate model",
    ),
    # --- control (Eq. 16-24, Figs 12-16)
    Claim(
        "fig12_pid",
        "Fig. 12, text",
        "Kp=9, Ki=0.9, Kd=0.2 ... reaches a steady state in 0.9s ... a certain amount of overshoot",
    ),
    Claim("fig13_scheme", "Fig. 13", "ui, ug, uf, u are used as inputs to the BP neural network"),
    Claim(
        "eq16_hidden_neurons",
        "Eq. 16; Fig. 14",
        "s_1 = sqrt(S + S_2 + (1~10)) ... The number of neurons in the hidden layer is 12",
    ),
    Claim(
        "eq17_18_activations",
        "Eq. 17-18",
        "logistic function for the output layer ... tanh ... for the hidden layer",
    ),
    Claim("eq19_pid_law", "Eq. 19", "u(k) = u(k-1) + K_p[u_g(k) - u_g(k-1)] + K_I u_g(k) + ..."),
    Claim(
        "eq20_24_learning",
        "Eq. 20-24",
        "weight coefficients are updated using the gradient descent method",
    ),
    Claim(
        "eq22_supervised",
        "Eq. 22; Abstract",
        "E(W,B) = 1/2 sum (t_z - W_z)^2; ... self-learning ... Realize the adaptive control",
    ),
    Claim("fig15_gains", "Fig. 15, text; Conclusion", "Kp=0.53, Ki=0.49, Kd=0.39"),
    Claim("fig16_settling", "Fig. 16, text; Abstract", "the overtime ts is only 0.02 s"),
    Claim(
        "fig16_overshoot",
        "Fig. 16, text",
        "the amount of overshoot has not been significantly reduced",
    ),
    Claim(
        "fig16_shortened",
        "Fig. 16, text",
        "the tuning time of BP-PID is shortened by 0.75s compared with the traditional PID",
    ),
    Claim(
        "improvement_96",
        "Abstract; Conclusion",
        "The adjustment time ... is 0.02s, which is 96% higher than ... traditional PID",
    ),
    Claim(
        "adaptive_control",
        "Fig. 16, text; Abstract; Conclusion",
        "When the load ... is changed ... adjust the weights ... Realize the ... adaptive control",
    ),
    # --- experiment (Figs 17-18)
    Claim("fig17_bench", "Fig. 17", "general assembly of the test stand"),
    Claim(
        "fig18_pid",
        "Fig. 18, text",
        "The input force is 5000 N. The adjustment time ... is 0.8s, and the overshoot is large",
    ),
    Claim(
        "fig18_bppid",
        "Fig. 18, text",
        "the adjustment time ... is 0.4s, with a slight decrease in the overshooting amount",
    ),
    Claim(
        "bench_improvement",
        "Fig. 18, text; Abstract",
        "0.8s (PID) ... 0.4s (BP-PID) on the bench; '96% higher' in the abstract",
    ),
    Claim("fig19_reference", "Experiment, text", "Figure 19 shows the test bench using the BP-PID"),
)


def claim(key: str) -> Claim:
    """The claim ``key`` of :data:`CLAIMS`.

    Parameters
    ----------
    key : str
        A key of one of :data:`CLAIMS`.

    Raises
    ------
    KeyError
        If the paper makes no such claim here (the message names the key).
    """
    for c in CLAIMS:
        if c.key == key:
            return c
    raise KeyError(f"no paper claim {key!r}")
