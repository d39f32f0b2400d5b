"""The pressure sweep's checks: every loop settles, the 2/3 load rule, the pick inside the
swept range, and the optimum the data's."""

from __future__ import annotations

import numpy as np

from hydrocli.doe.optimum import MinimumVerdict, edge_of
from hydrocli.outputs import check
from hydrocli.stages.pressure_sweep.params import LOAD_PRESSURE_RATIO, UNITS
from hydrocli.stages.pressure_sweep.sweep import Grid

__all__ = ["inside_check", "load_check", "optimum_checks", "stable_check"]


def stable_check(rho: np.ndarray, g: Grid) -> dict:
    """Every simulated loop settles: no cell's linearisation has a pole on or outside |z| = 1."""
    bad = int(np.sum(rho >= 1.0))
    worst = float(np.nanmax(rho)) if np.isfinite(rho).any() else float("nan")
    where = ""
    if bad:
        i = np.flatnonzero(np.any(rho >= 1.0, axis=1))
        where = (
            f"; pressures {', '.join(f'{p / 1e6:.4g}' for p in g.pressures[i])} MPa are left "
            "out of the fit and the choice"
        )
    return check(
        "sweep_loops_stable",
        bad,
        0,
        "",
        "<=",
        f"{bad} of {rho.size} cells have an unstable loop on their linearisation (largest "
        f"|z| {worst:.4g}){where}",
    )


def load_check(p_L_max: float, limit: float, top: float = float("inf")) -> dict:
    """p_L at the largest force within 2/3 of the pressure passed on (``top``: the band's)."""
    needed = p_L_max / LOAD_PRESSURE_RATIO
    short = needed > top
    return check(
        "load_pressure_within_2/3_supply",
        p_L_max,
        limit,
        "Pa",
        "<=",
        f"p_L at the largest force {p_L_max / 1e6:.3f} MPa "
        + ("is within" if p_L_max <= limit else "exceeds")
        + f" 2/3 of the pressure passed on, {limit / 1e6:.3f} MPa"
        + (
            f"; the rule asks {needed / 1e6:.3f} MPa, above the swept band's top "
            f"{top / 1e6:.4g} MPa"
            if short and p_L_max > limit
            else ""
        ),
    )


def inside_check(pressures: np.ndarray, chosen: float, raised: bool = False) -> dict:
    """The rule's pick lies inside the swept range, by at least half a grid step.

    The pick before the 2/3 rule's floor is judged: a floor at the top of a bench-derived band
    is the design rule, not a trend that goes on beyond the range.  When the floor ``raised``
    the pick, only the top edge counts -- a pick at the bottom would be raised all the same.
    """
    lo, hi = float(pressures.min()), float(pressures.max())
    step = 0.5 * float(np.max(np.diff(pressures))) if pressures.size > 1 else 0.0
    inside = hi - chosen if raised else min(chosen - lo, hi - chosen)
    edge = "the highest" if raised or edge_of(pressures, chosen) != "low" else "the lowest"
    return check(
        "operating_pressure_inside_swept_range",
        inside,
        step,
        "Pa",
        ">=",
        f"the rule's pick, {chosen / 1e6:.4g} MPa, lies {inside / 1e6:.3g} MPa from "
        f"{edge} swept pressure ("
        + (
            "inside the range" + ("; the 2/3 rule raises it" if raised else "")
            if inside >= step
            else "at the edge: the best pressure may lie beyond the range; extend it"
        )
        + ")",
    )


def optimum_checks(v: MinimumVerdict, degree: int, crit: str) -> list[dict]:
    """Is the optimum the data's: bracketed by higher points, and the fit's minimum near it."""
    what = f"the degree-{degree} fit's minimum of the summed {crit} ({v.verdict})"
    return [
        check(
            "optimum_bracketed_by_data",
            v.bracket,
            v.tolerance,
            UNITS[crit],
            ">=",
            f"{what}: {v.reason}"
            if v.bracket < v.tolerance
            else f"the data rise by {v.bracket:.4g} or more on both sides of their best point",
        ),
        check(
            "fitted_minimum_near_data_minimum",
            v.distance,
            v.spacing,
            "Pa",
            "<=",
            f"{what}: {v.reason}",
        ),
    ]
