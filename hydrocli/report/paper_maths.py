"""The paper audit's internal-consistency computations, on the paper's printed numbers alone.

Each function recomputes one of the paper's figures from its other printed numbers (Eq. 14's
omega_m, Eq. 15's poles, Table 4 from Table 3, ...); tests check each against a hand
calculation.  Only :mod:`hydrocli.report` imports this module (the paper audit's checks).
"""

from __future__ import annotations

import math

import numpy as np

from hydrocli import paper

__all__ = [
    "eq14_omega_m",
    "eq15_omega_m",
    "eq14_denominator",
    "eq15_poles",
    "eq14_poles",
    "eq15_dc_gain",
    "eq14_dc_gain",
    "improvement_percent",
    "inlet_pressure_table1",
    "table4_recomputed",
    "eq16_hidden_range",
    "sensor_gain_with_g0",
    "valve_coefficient_ratio",
    "optimum_load_limit",
    "bench_improvement_percent",
    "omega_r_window_ratio",
    "nyquist_over_omega_h",
]


def eq14_omega_m() -> float:
    """omega_m [rad/s] of Eq. 14's numerator ``107.74 s^2 + 8.62e4`` (= s^2/omega_m^2 + 1)."""
    a, _, c = paper.EQ14_NUMERATOR
    return math.sqrt(c / a)


def eq15_omega_m() -> float:
    """omega_m [rad/s] of Eq. 15's numerator ``5.92e-2 s^2 + 3.26``."""
    a, _, c = paper.EQ15_NUMERATOR
    return math.sqrt(c / a)


def eq14_denominator(omega_r: float | None = None) -> tuple[float, ...]:
    """Eq. 14's denominator ``(s/omega_r + 1)(s^2/59536 + 1.64e-3 s + 1)``, expanded, highest
    power first (its s coefficient is ``1.64e-3 + 1/omega_r``; default omega_r: the paper's)."""
    w = paper.value("omega_r") if omega_r is None else omega_r
    return paper.expand_eq14(paper.value("K_q"), w)[1]


def eq15_poles() -> np.ndarray:
    """Poles of Eq. 15 as printed (roots of its denominator) [rad/s], sorted."""
    return np.sort_complex(np.roots(paper.EQ15_DENOMINATOR))


def eq14_poles(omega_r: float | None = None) -> np.ndarray:
    """Poles of Eq. 14's structure at ``omega_r`` (default 0.277) [rad/s], sorted: ``-omega_r``
    and the hydraulic pair."""
    return np.sort_complex(np.roots(eq14_denominator(omega_r)))


def eq15_dc_gain() -> float:
    """DC gain of Eq. 15 as printed (numerator over denominator constant)."""
    return paper.EQ15_NUMERATOR[-1] / paper.EQ15_DENOMINATOR[-1]


def eq14_dc_gain() -> float:
    """DC gain of Eq. 14 at the identified K_q: ``K_q 8.62e4``."""
    return paper.value("K_q") * paper.EQ14_NUMERATOR[-1]


def improvement_percent() -> float:
    """The BP-PID's settling-time improvement from the paper's own settling times [%]."""
    t_pid, t_bp = paper.value("pid_settling_time"), paper.value("bppid_settling_time")
    return 100.0 * (t_pid - t_bp) / t_pid


def inlet_pressure_table1() -> float:
    """Load pressure [Pa] at the paper's 10 kN on Table 1's cylinder (D 63 mm, d 35 mm)."""
    area = paper.annulus_area(paper.value("bore"), paper.value("rod"))
    return paper.value("max_load") / area


def table4_recomputed() -> dict[str, tuple[list[float], list[float], float]]:
    """Table 4 recomputed from Table 3's 16 runs: factor -> (K1-4, k1-4, R)."""
    out = {}
    for column, name in enumerate(paper.FACTOR_LETTERS):
        _, K, k, R = paper.range_analysis(paper.TABLE3, column)
        out[name] = (K, k, R)
    return out


def _table4_mismatches(rel: float = 2e-3) -> list[str]:
    """Cells of the printed Table 4 that Table 3 does not give (relative ``rel``)."""
    bad = []
    for name, (K, k, R) in table4_recomputed().items():
        pK, pk, pR = paper.TABLE4[name]
        cells = [(f"K{i + 1}", a, b) for i, (a, b) in enumerate(zip(pK, K, strict=True))]
        cells += [(f"k{i + 1}", a, b) for i, (a, b) in enumerate(zip(pk, k, strict=True))]
        cells += [("R", pR, R)]
        letter = paper.FACTOR_LETTERS[name]
        bad += [
            f"{letter} {cell} printed {a:.6g}, Table 3 gives {b:.6g}"
            for cell, a, b in cells
            if abs(a - b) > rel * max(abs(b), 1e-12)
        ]
    return bad


def eq16_hidden_range(inputs: int, outputs: int) -> dict[str, tuple[float, float]]:
    """Hidden-layer sizes Eq. 16 allows for S inputs and S_2 outputs (the paper: 4 and 3):
    ``printed`` ``sqrt(S + S_2 + a)`` and ``common`` ``sqrt(S + S_2) + a``, for a = 1 and 10."""
    n = inputs + outputs
    return {
        "printed": (math.sqrt(n + 1), math.sqrt(n + 10)),
        "common": (math.sqrt(n) + 1, math.sqrt(n) + 10),
    }


def sensor_gain_with_g0() -> float:
    """Eq. 10's gain [V/N] with Table 1's 1000 kg range at standard gravity."""
    return paper.value("sensor_output_range") / paper.value("sensor_range")


def valve_coefficient_ratio(p_s: float, p_L: float, x_v: float) -> tuple[float, float]:
    """``K_q / K_c`` from Eq. 2 and 3 (any C_d W and rho cancel) and Eq. 4's
    ``2 (p_s - p_L) / x_v``, at pressures [Pa] (``p_s > p_L``) and opening ``x_v`` [m] > 0."""
    cdw, rho = 0.61 * 0.01, 870.0  # cancel in the ratio; any positive values do
    k_q = cdw * math.sqrt((p_s - p_L) / rho)
    k_c = cdw * x_v * math.sqrt((p_s - p_L) / rho) / (2.0 * (p_s - p_L))
    return k_q / k_c, 2.0 * (p_s - p_L) / x_v


def optimum_load_limit() -> float:
    """The load pressure the paper's own 2/3 rule allows at its optimum: 2/3 x 5.58 MPa [Pa]."""
    return float(paper.value("load_pressure_ratio")) * float(paper.value("optimal_pressure"))


def bench_improvement_percent() -> float:
    """The bench's settling-time improvement, PID 0.8 s -> BP-PID 0.4 s (Fig. 18) [%]."""
    pid = float(paper.value("bench_pid_settling_time"))
    return 100.0 * (pid - float(paper.value("bench_bppid_settling_time"))) / pid


def omega_r_window_ratio() -> tuple[float, float]:
    """The identified pole's time constant [s] and the estimation window in units of it."""
    tau = 1.0 / float(paper.value("omega_r"))
    start, stop = paper.value("estimation_window")
    return tau, (stop - start) / tau


def nyquist_over_omega_h() -> float:
    """The Nyquist frequency of the paper's 0.01 s sampling over its omega_h = 244 rad/s."""
    return math.pi / float(paper.value("datagen_sample_time")) / float(paper.value("omega_h"))
