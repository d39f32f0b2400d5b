"""The paper's numbers: every value it reports (:data:`REFERENCES`) and its tables.

Part of :mod:`hydrocli.paper` (which re-exports every name); read it through that module.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = [
    "G0",
    "Reference",
    "Run",
    "REFERENCES",
    "TABLE2",
    "TABLE3",
    "TABLE4",
    "FACTOR_LETTERS",
    "STAGE_SECTIONS",
    "EQ14_NUMERATOR",
    "EQ14_HYDRAULIC",
    "EQ15_NUMERATOR",
    "EQ15_DENOMINATOR",
    "reference",
    "value",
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
    """
    return reference(key).value
