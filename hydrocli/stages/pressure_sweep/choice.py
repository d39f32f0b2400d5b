"""The pressure sweep's answer: the summed error fitted by polynomials, each fit's minimum
judged against the data, the trade-off rules' recommendations, and the pressure passed on."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.polynomial import Polynomial

from hydrocli.doe.optimum import (
    SUPPORTED,
    MinimumVerdict,
    Recommendation,
    judge_minimum,
    recommend_error_power,
    recommend_within_best,
)
from hydrocli.plant.params import PlantParams
from hydrocli.stages.pressure_sweep.params import LOAD_PRESSURE_RATIO, MEASURES, Params

__all__ = [
    "by_measure",
    "choose",
    "fitted_minimum",
    "hydraulic_power",
    "judge",
    "note",
    "operating_choice",
    "recommendations",
    "trend",
]


def fitted_minimum(p: np.ndarray, y: np.ndarray, degree: int, n_eval: int = 2001) -> dict[str, Any]:
    """Fit ``y(p)`` (``p`` [Pa]) with a polynomial and find its minimum on the swept range.

    Returns the minimum's ``pressure`` [Pa] and ``value``, ``interior`` (a stationary point
    inside the range, not an end), ``coefficients`` (in the fit's scaled domain, as numpy's
    ``Polynomial.fit``), ``domain`` and ``r2``; ``n_eval`` points of a dense grid are searched
    besides the stationary points.
    """
    poly = Polynomial.fit(p, y, degree)
    lo, hi = float(np.min(p)), float(np.max(p))
    grid = np.linspace(lo, hi, n_eval)
    roots = poly.deriv().roots()
    real = roots[np.abs(roots.imag) < 1e-9].real
    # the ends, a dense grid and the exact stationary points inside the range
    cands = np.concatenate([[lo, hi], grid, real[(real > lo) & (real < hi)]])
    vals = poly(cands)
    k = int(np.argmin(vals))
    span = hi - lo
    at_edge = min(abs(cands[k] - lo), abs(cands[k] - hi)) <= 1e-6 * span
    resid = y - poly(p)
    ss = float(np.sum((y - np.mean(y)) ** 2))
    return {
        "degree": degree,
        "pressure": float(cands[k]),
        "value": float(vals[k]),
        "interior": bool(not at_edge),
        "coefficients": [float(c) for c in poly.coef],
        "domain": [float(d) for d in poly.domain],
        "r2": float(1.0 - np.sum(resid**2) / ss) if ss > 0 else 1.0,
    }


def judge(p: np.ndarray, y: np.ndarray, fitted: float, tie: float) -> MinimumVerdict:
    """The fitted minimum against the data (ties: ``tie`` x the largest summed error)."""
    return judge_minimum(p, y, fitted, tie * float(np.max(np.abs(y))), scale=1e-6, unit="MPa")


def hydraulic_power(plant: PlantParams, supply: np.ndarray) -> np.ndarray:
    """Hydraulic power the pump delivers at each settled supply, ``p_s (Q_pump - C_pump p_s)``
    [W].

    Holding a force the piston barely moves, so nearly all of it leaves as heat through the
    relief valve and the servo valve's lands (throttling).
    """
    ps = np.asarray(supply, dtype=float)
    return ps * np.maximum(plant.Q_pump - plant.C_pump * ps, 0.0)


def recommendations(
    params: Params, pressures: np.ndarray, summed: np.ndarray, power: np.ndarray
) -> dict[str, Recommendation]:
    """Both trade-off rules' recommended pressures on the summed error (``power`` [W])."""
    n = params.fit_points
    return {
        "within_best": recommend_within_best(
            pressures, summed, params.within, n_eval=n, scale=1e-6, unit="MPa"
        ),
        "error_power": recommend_error_power(
            pressures, summed, power, params.power_weight, n_eval=n, scale=1e-6, unit="MPa"
        ),
    }


def operating_choice(verdict: MinimumVerdict, fitted: float, raw_best: float) -> tuple[float, str]:
    """The fitted-minimum criterion's pressure [Pa] and its rule in one line.

    The fitted minimum when the data support it; otherwise (a spurious, displaced or edge
    minimum) the raw best swept point: a polynomial's vertex is not passed on as an optimum
    the data do not show.
    """
    if verdict.verdict == SUPPORTED:
        return fitted, f"the fitted minimum {fitted / 1e6:.4g} MPa (supported by the data)"
    return raw_best, (
        f"the raw best swept point {raw_best / 1e6:.4g} MPa: the fitted minimum "
        f"({fitted / 1e6:.4g} MPa) is {verdict.verdict}"
    )


def choose(
    params: Params,
    pressures: np.ndarray,
    y: np.ndarray,
    power: np.ndarray,
    verdict: MinimumVerdict,
    p_opt: float,
    p_L_max: float,
) -> tuple[float, str, dict[str, Any]]:
    """The pressure passed on, its rule in words, and every rule's answer (for the results)."""
    fit_pressure, fit_rule = operating_choice(verdict, p_opt, float(pressures[np.argmin(y)]))
    recs = recommendations(params, pressures, y, power)
    if params.recommend == "fitted_minimum":
        op_pressure, rule = fit_pressure, f"the fitted-minimum criterion: {fit_rule}"
    else:
        rec = recs[params.recommend]
        op_pressure, rule = rec.pressure, f"{rec.rule}: {rec.reason}"
    pick = op_pressure
    floor = p_L_max / LOAD_PRESSURE_RATIO
    if params.load_rule and op_pressure < floor <= float(pressures.max()):
        op_pressure = floor
        rule += f"; raised to p_L(max load) / (2/3) = {floor / 1e6:.4g} MPa (the 2/3 design rule)"
    return (
        op_pressure,
        rule,
        {
            "recommend": params.recommend,
            "recommended_pressure": op_pressure,
            "rule_pressure": pick,
            "recommendations": {
                **{k: r.as_dict() for k, r in recs.items()},
                "fitted_minimum": {"pressure": fit_pressure, "reason": fit_rule},
            },
        },
    )


def by_measure(params: Params, pressures: np.ndarray, summed: dict) -> dict[str, Any]:
    """Each error measure's raw best pressure and fitted minimum, with its verdict."""
    out = {}
    for m in MEASURES:
        fm = fitted_minimum(pressures, summed[m], params.degree, params.fit_points)
        jm = judge(pressures, summed[m], fm["pressure"], params.tie_tolerance)
        out[m] = {
            "raw_best_pressure": float(pressures[int(np.argmin(summed[m]))]),
            "fitted_minimum": fm["pressure"],
            "interior": fm["interior"],
            "minimum": jm.verdict,
            "trend": jm.trend,
        }
    return out


def trend(y: np.ndarray) -> str:
    """``falling`` / ``rising`` if the summed error is monotonic over the pressures, else ``no``."""
    d = np.diff(y)
    if d.size and np.all(d < 0):
        return "falling"
    if d.size and np.all(d > 0):
        return "rising"
    return "no"


def note(p_opt: float, interior: bool, raw: float, minima: list[float], trend: str) -> str:
    """The results' one-paragraph note on the fitted optimum [Pa] and the raw best point."""
    where = "inside the range" if interior else "at the edge of the range"
    why = ""
    if trend == "falling":
        why = (
            " The summed error falls monotonically with pressure (K_q grows with"
            " sqrt(p_s - p_L), so the fixed-gain loop gets faster and the supply limit recedes):"
            " the best pressure is the top of the range, and an interior fitted minimum is an"
            " artefact of the polynomial, not of the data."
        )
    return (
        f"Fitted optimum {p_opt / 1e6:.3f} MPa ({where}); raw best grid point {raw / 1e6:.3f} MPa;"
        f" fitted minima over the degrees span {min(minima) / 1e6:.3f}-{max(minima) / 1e6:.3f}"
        f" MPa.{why}"
    )
