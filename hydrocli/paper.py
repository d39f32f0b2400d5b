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

This module imports only the standard library, so reading it costs nothing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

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

#: Standard gravity [m/s^2], for the sensor range the paper gives in kg.
G0 = 9.80665


@dataclass(frozen=True)
class Reference:
    """One number (or list, or word) the paper reports.

    Attributes
    ----------
    key : str
        Unique name, ``snake_case`` (e.g. ``"optimal_pressure"``).
    value : Any
        The value in SI units (a float, int, str, or a tuple of them).
    unit : str
        SI unit of ``value``; ``""`` when dimensionless or unstated (``note`` says which).
    where : str
        Where the paper gives it: ``"Table 1"``, ``"Eq. 11"``, ``"Fig. 3, text"``, ...
    note : str
        How the paper states it, when the SI value alone could mislead.
    """

    key: str
    value: Any
    unit: str
    where: str
    note: str = ""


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


@dataclass(frozen=True)
class Run:
    """One row of Table 3: the levels' printed values and the simulated overshoot.

    Attributes
    ----------
    serial : int
        Run number, 1-16.
    levels : tuple of float
        Printed values of factors A-E (K_sv, K_q, K_ce, omega_r, omega_h), unstated units.
    overshoot : float
        Printed overshoot (column headed "%"; the values 0.5-0.9 read as fractions).
    """

    serial: int
    levels: tuple[float, float, float, float, float]
    overshoot: float


# --------------------------------------------------------------------------- helpers
def annulus_area(bore: float, rod: float) -> float:
    """Annulus area pi/4 (D^2 - d^2) [m^2] of a cylinder of bore ``bore`` and rod ``rod`` [m].

    Parameters
    ----------
    bore, rod : float
        Piston and rod diameter [m].

    Returns
    -------
    float
        The annulus (effective) area [m^2].
    """
    return math.pi / 4.0 * (bore**2 - rod**2)


def implied_rod(bore: float, load: float, pressure: float) -> float:
    """Rod diameter [m] at which ``load`` [N] needs ``pressure`` [Pa] on a bore [m].

    Parameters
    ----------
    bore : float
        Piston diameter [m].
    load : float
        Force [N].
    pressure : float
        Load pressure [Pa].

    Returns
    -------
    float
        ``sqrt(D^2 - 4 F / (pi p))``; 0 when even a rodless piston needs more than ``pressure``.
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


# --------------------------------------------------------------------------- tables
#: Factor letters of Tables 2-4 and the linear-model parameter each stands for.
FACTOR_LETTERS: dict[str, str] = {
    "K_sv": "A",
    "K_q": "B",
    "K_ce": "C",
    "omega_r": "D",
    "omega_h": "E",
}

#: Table 2 (factor levels, unstated units), E level 4 corrected ("30" printed; see MISPRINTS).
TABLE2: dict[str, tuple[float, ...]] = {
    "K_sv": (8.0, 11.11, 14.0, 17.0),
    "K_q": (7.0, 10.0, 13.0, 16.0),
    "K_ce": (6.4, 9.4, 12.4, 15.4),
    "omega_r": (0.168, 0.268, 0.368, 0.468),
    "omega_h": (214.0, 244.0, 274.0, 304.0),
}

#: Table 3 (the 16 runs of L16(4^5) and their overshoot), as printed.
TABLE3: tuple[Run, ...] = tuple(
    Run(n, (a, b, c, d, e), o)
    for n, a, b, c, d, e, o in (
        (1, 8, 7, 6.4, 0.186, 214, 0.503),
        (2, 8, 10, 9.4, 0.286, 244, 0.609),
        (3, 8, 13, 12.4, 0.386, 274, 0.666),
        (4, 8, 16, 15.4, 0.486, 304, 0.704),
        (5, 11.11, 7, 9.4, 0.386, 304, 0.658),
        (6, 11.11, 10, 6.4, 0.486, 274, 0.820),
        (7, 11.11, 13, 15.4, 0.186, 244, 0.515),
        (8, 11.11, 16, 12.4, 0.286, 214, 0.703),
        (9, 14, 7, 12.4, 0.486, 244, 0.710),
        (10, 14, 10, 15.4, 0.386, 214, 0.700),
        (11, 14, 13, 6.4, 0.286, 304, 0.811),
        (12, 14, 16, 9.4, 0.186, 274, 0.734),
        (13, 17, 7, 15.4, 0.286, 274, 0.575),
        (14, 17, 10, 12.4, 0.186, 304, 0.604),
        (15, 17, 13, 9.4, 0.486, 214, 0.866),
        (16, 17, 16, 6.4, 0.386, 244, 0.889),
    )
)

#: Table 4 (range analysis of the overshoot) as printed: factor -> (K1-4, k1-4, R).
TABLE4: dict[str, tuple[tuple[float, ...], tuple[float, ...], float]] = {
    "K_sv": ((2.482, 2.696, 2.955, 2.934), (0.6205, 0.674, 0.73875, 0.7335), 0.11825),
    "K_q": ((2.446, 2.733, 2.858, 3.03), (0.6115, 0.68325, 0.7145, 0.7575), 0.146),
    "K_ce": ((3.0, 2.867, 2.683, 2.494), (0.75, 0.71675, 0.67075, 0.6235), 0.1265),
    "omega_r": ((2.356, 2.698, 2.913, 3.1), (0.589, 0.6745, 0.72825, 0.775), 0.186),
    "omega_h": ((2.772, 2.723, 2.795, 2.777), (0.693, 0.68075, 0.69875, 0.69425), 0.018),
}

#: Eq. 14: numerator K_q (107.74 s^2 + 8.62e4) and the hydraulic factor s^2/59536 +
#: 1.64e-3 s + 1 of the denominator (highest power first).
EQ14_NUMERATOR = (107.74, 0.0, 8.62e4)
EQ14_HYDRAULIC = (1.0 / 59536.0, 1.64e-3, 1.0)
#: Eq. 15 as printed (highest power first).
EQ15_NUMERATOR = (5.92e-2, 0.0, 3.26)
EQ15_DENOMINATOR = (6.02e-5, 5.92e-2, 1.64e-3, 1.0)

#: Where in the paper each step of the study is (section, tables, figures, equations).
STAGE_SECTIONS: dict[str, str] = {
    "sizing": "Hydraulic control system design, Table 1",
    "pressure_sweep": "Figs 2–3 (optimal working pressure)",
    "orthogonal": "Tables 2–4 (which parameters to identify)",
    "datagen": "Figs 6–8 (excitation and response)",
    "identify": "Eq. 12–15, Figs 9–11",
    "tune": "Eq. 16–24, Figs 12–16",
    "bench": "Figs 17–18 (5000 N step)",
}


# --------------------------------------------------------------------------- references
def _refs(*items: Reference) -> dict[str, Reference]:
    out: dict[str, Reference] = {}
    for r in items:
        if r.key in out:
            raise ValueError(f"duplicate paper reference {r.key!r}")
        out[r.key] = r
    return out


_SWEEP_MPA = (4.246, 4.468, 4.684, 4.904, 5.122, 5.34, 5.558, 5.776, 5.994, 6.225, 6.375)

#: Every number the paper reports, by key.
REFERENCES: dict[str, Reference] = _refs(
    # --- design (section "Hydraulic control system design", Table 1)
    Reference("rated_pressure", 6.0e6, "Pa", "Hydraulic control system design, text"),
    Reference("max_load", 1.0e4, "N", "Hydraulic control system design, text", "10 KN"),
    Reference("stroke", 0.1, "m", "Hydraulic control system design, text", "left and right stroke"),
    Reference("bore", 0.063, "m", "Table 1", "D = 63 mm"),
    Reference("rod", 0.035, "m", "Table 1", "d = 35 mm"),
    Reference("motor_power", 5.5e3, "W", "Table 1", "Y2-132S-4"),
    Reference("valve_rated_flow", 20.0 / 6e4, "m^3/s", "Table 1", "printed without unit: 20"),
    Reference("relief_rated_flow", 30.0 / 6e4, "m^3/s", "Table 1", "30 L/min"),
    Reference(
        "sensor_range", 1000.0 * G0, "N", "Table 1, Eq. 10", "0-1000 kg (Eq. 10 reads 10 kN)"
    ),
    Reference("sensor_output_range", 10.0, "V", "Table 1, Eq. 10", "0-10 V"),
    Reference("pressure_line_inner_diameter", 0.016, "m", "Table 1", "seamless steel pipe"),
    Reference("pressure_line_wall", 0.002, "m", "Table 1"),
    Reference("load_pressure_ratio", 2.0 / 3.0, "", "design criterion p_L <= 2/3 p_s"),
    Reference("max_inlet_pressure", 4.25e6, "Pa", "Hydraulic control system design, text"),
    Reference("max_working_pressure", 6.375e6, "Pa", "Hydraulic control system design, text"),
    Reference("amplifier_max_current", 0.81, "A", "Other modules, text", "NB2000"),
    Reference("amplifier_supply_voltage", 24.0, "V", "Other modules, text", "24 DC"),
    Reference("sensor_gain", 1e-3, "V/N", "Eq. 10", "10 V / 10000 N"),
    Reference("amplifier_gain", 33.75e-3, "A/V", "Eq. 11", "810 mA / 24 V"),
    # --- pressure sweep (Figs 2-3)
    Reference(
        "sweep_pressures",
        tuple(p * 1e6 for p in _SWEEP_MPA),
        "Pa",
        "Fig. 2, text",
        "'4.25MPa~6.4MPa is divided into 11 points'",
    ),
    Reference("sweep_force_range", (0.0, 1.0e4), "N", "Fig. 2", "step inputs up to 10000 N"),
    Reference(
        "no_effect_below_force",
        2.0e3,
        "N",
        "Fig. 2, text",
        "'below 2000N ... the relief valve operating pressure has almost no effect'",
    ),
    Reference(
        "no_change_above_pressure",
        6.375e6,
        "Pa",
        "Hydraulic control system design, text",
        "'When Ps>6.375MPa ... no change'",
    ),
    Reference(
        "optimal_pressure",
        5.58e6,
        "Pa",
        "Fig. 3, text; Conclusion",
        "polynomial fit of the cumulative error; degree not stated",
    ),
    # --- orthogonal test (Tables 2-4)
    Reference("orthogonal_array", "L16(4^5)", "", "Table 3, text"),
    Reference("orthogonal_runs", 16, "", "Table 3"),
    Reference("orthogonal_response", "overshoot", "", "Tables 3-4, text"),
    Reference(
        "table4_R",
        tuple(TABLE4[n][2] for n in FACTOR_LETTERS),
        "",
        "Table 4",
        "range R of the overshoot, factors A-E (K_sv, K_q, K_ce, omega_r, omega_h)",
    ),
    Reference(
        "table4_ranking",
        tuple(sorted(TABLE4, key=lambda n: -TABLE4[n][2])),
        "",
        "Table 4",
        "factors by printed R, largest first",
    ),
    Reference(
        "identified_parameters",
        ("K_q", "omega_r"),
        "",
        "Abstract; Conclusion; Eq. 14",
        "the text after Table 4 names omega_h instead",
    ),
    # --- identification (Eq. 13-15, Figs 6-11)
    Reference("datagen_steps", 1002, "", "Figs 6-8, text", "'1002 groups of step signals'"),
    Reference("datagen_duration", 10.0, "s", "Figs 6-8, text"),
    Reference("datagen_range", (0.0, 1.0e4), "N", "Figs 6-8, text", "'0 to 10000null'"),
    Reference("datagen_sample_time", 0.01, "s", "Fig. 8, text"),
    Reference("estimation_window", (0.0, 5.0), "s", "Fig. 10, text", "'the first 5s'"),
    Reference("validation_window", (5.0, 10.0), "s", "Fig. 10, text", "'the last 5s'"),
    Reference("fit_before_percent", 45.7, "%", "Fig. 9, text"),
    Reference("fit_after_percent", 78.4, "%", "Fig. 11, text"),
    Reference("K_q", 3.78e-5, "", "Fig. 11, text", "'Kq-flow gain coefficient'; unit unstated"),
    Reference(
        "omega_r",
        0.277,
        "",
        "Fig. 11, text",
        "'Wr-stiffness damping ratio'; unit unstated",
    ),
    Reference("eq14_numerator", EQ14_NUMERATOR, "", "Eq. 14", "multiplied by K_q"),
    Reference(
        "eq14_hydraulic_denominator",
        EQ14_HYDRAULIC,
        "",
        "Eq. 14",
        "s^2/59536 + 1.64e-3 s + 1: omega_h = 244 rad/s, 2 xi_h / omega_h = 1.64e-3",
    ),
    Reference("omega_h", 244.0, "rad/s", "Eq. 14", "sqrt(59536)"),
    Reference("eq15_numerator", EQ15_NUMERATOR, "", "Eq. 15"),
    Reference("eq15_denominator", EQ15_DENOMINATOR, "", "Eq. 15"),
    Reference("eq15_dc_gain", EQ15_NUMERATOR[-1] / EQ15_DENOMINATOR[-1], "", "Eq. 15"),
    # --- control (Eq. 16-24, Figs 12-16)
    Reference("pid_gains", (9.0, 0.9, 0.2), "", "PID control, text", "Kp, Ki, Kd of Eq. 19"),
    Reference("pid_settling_time", 0.9, "s", "Fig. 12, text", "unit step; band not stated"),
    Reference("bppid_inputs", 4, "", "Fig. 14", "u_i, u_f, u_g, u"),
    Reference("bppid_hidden", 12, "", "Fig. 14, Eq. 16"),
    Reference("bppid_outputs", 3, "", "Fig. 14", "Kp, Ki, Kd"),
    Reference("bppid_final_gains", (0.53, 0.49, 0.39), "", "Fig. 15, text; Conclusion"),
    Reference("bppid_settling_time", 0.02, "s", "Fig. 16, text; Abstract"),
    Reference("bppid_settling_reduction", 0.75, "s", "Fig. 16, text", "'shortened by 0.75s'"),
    Reference("improvement_percent", 96.0, "%", "Abstract; Conclusion", "'96% higher'"),
    # --- experiment (Figs 17-18)
    Reference("bench_step_force", 5000.0, "N", "Fig. 18, text"),
    Reference("bench_pid_settling_time", 0.8, "s", "Fig. 18, text", "criterion not stated"),
    Reference("bench_bppid_settling_time", 0.4, "s", "Fig. 18, text", "criterion not stated"),
)


def reference(key: str) -> Reference:
    """The paper's reference ``key``.

    Parameters
    ----------
    key : str
        A key of :data:`REFERENCES`.

    Returns
    -------
    Reference

    Raises
    ------
    KeyError
        If the paper reports no such number (the message names the key).
    """
    try:
        return REFERENCES[key]
    except KeyError:
        raise KeyError(f"the paper reports no {key!r}") from None


def value(key: str) -> Any:
    """The value (SI) of the paper's reference ``key``; see :func:`reference`.

    Parameters
    ----------
    key : str
        A key of :data:`REFERENCES`.

    Returns
    -------
    Any
    """
    return reference(key).value


# --------------------------------------------------------------------------- misprints
def _table4_c() -> tuple[float, float, float]:
    _, K, k, R = range_analysis(TABLE3, 2)
    return round(K[0], 6), round(k[0], 6), round(R, 6)


def _eq14_at_identified() -> tuple[tuple[float, ...], tuple[float, ...]]:
    return expand_eq14(value("K_q"), value("omega_r"))


def _misprints() -> dict[str, Misprint]:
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

    Returns
    -------
    Misprint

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

    Returns
    -------
    Claim

    Raises
    ------
    KeyError
        If the paper makes no such claim here (the message names the key).
    """
    for c in CLAIMS:
        if c.key == key:
            return c
    raise KeyError(f"no paper claim {key!r}")
