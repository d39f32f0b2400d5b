"""hydrocli.doe.optimum: a fitted minimum judged against the data (spurious optima flagged)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.polynomial import Polynomial

from hydrocli.doe.optimum import (
    AT_EDGE,
    DISPLACED,
    SPURIOUS,
    SUPPORTED,
    judge_minimum,
    trend,
)

P = np.linspace(4.25e6, 6.375e6, 11)


def vertex(p: np.ndarray, y: np.ndarray) -> float:
    """Vertex of the least-squares parabola (by hand: -b / 2a of the fitted coefficients)."""
    c, b, a = Polynomial.fit(p, y, 2).convert().coef
    return -b / (2 * a)


def test_trend_reads_steps_within_the_tolerance_as_ties():
    assert trend([5, 4, 3, 2]) == "falling"
    assert trend([1, 2, 2.5]) == "rising"
    assert trend([5, 4, 4.05, 2], tolerance=0.1) == "falling"  # a 0.05 bump is noise
    assert trend([5, 4, 4.5, 2], tolerance=0.1) == "no"
    assert trend([3, 3.01, 2.99], tolerance=0.05) == "flat"
    assert trend([7.0]) == "flat"


def test_monotone_data_with_an_interior_vertex_is_spurious():
    # the late-window pattern: a steep monotone fall to ~0, whose parabola has its vertex
    # inside the range though every point is below the one before
    y = 866.0 * np.exp(-(P - P[0]) / 2.0e5)
    p_v = vertex(P, y)
    assert P[0] < p_v < P[-1]
    v = judge_minimum(P, y, p_v, tolerance=0.01 * y.max(), scale=1e-6, unit="MPa")
    assert v.verdict == SPURIOUS and v.spurious and v.trend == "falling"
    assert v.fitted_interior and v.data_best == P[-1] and v.bracket == 0.0
    assert v.distance == pytest.approx(P[-1] - p_v)
    assert "artefact" in v.reason and f"{p_v * 1e-6:.4g} MPa" in v.reason


def test_monotone_data_minimum_at_the_edge_is_at_edge_not_an_optimum():
    y = 1e7 / P
    v = judge_minimum(P, y, P[-1])
    assert v.verdict == AT_EDGE and not v.spurious and v.distance == 0.0
    assert "high end" in v.reason
    assert judge_minimum(P, y[::-1], P[0]).verdict == AT_EDGE  # rising: best at the low end


def test_flat_data_is_spurious_wherever_the_fit_puts_its_minimum():
    y = 100.0 + 0.001 * np.sin(np.arange(P.size))
    for p_min in (P[0], P[5]):
        v = judge_minimum(P, y, p_min, tolerance=0.01)
        assert v.verdict == SPURIOUS and v.trend == "flat"


def test_bracketed_minimum_is_supported_and_a_distant_fit_displaced():
    y = (P - 5.3e6) ** 2 * 1e-9 + 7.0
    p_v = vertex(P, y)
    assert p_v == pytest.approx(5.3e6, rel=1e-9)  # the hand calculation
    v = judge_minimum(P, y, p_v)
    assert v.verdict == SUPPORTED and v.trend == "no" and v.bracket > 0
    assert v.spacing == pytest.approx(P[1] - P[0])
    far = judge_minimum(P, y, 6.2e6)
    assert far.verdict == DISPLACED and far.distance > far.spacing


def test_order_of_the_points_does_not_matter():
    y = 1e7 / P
    rng = np.random.default_rng(0)
    k = rng.permutation(P.size)
    assert judge_minimum(P[k], y[k], 5.6e6) == judge_minimum(P, y, 5.6e6)


def test_bad_input_raises():
    with pytest.raises(ValueError, match="2 or more"):
        judge_minimum([1.0], [2.0], 1.0)
    with pytest.raises(ValueError):
        judge_minimum([1.0, 2.0], [2.0, 3.0, 4.0], 1.0)


def test_at_edge_names_the_end_the_fit_is_at():
    """Issue 25: 'best at the low end (20.25 MPa)' on a 13.5-21 MPa band."""
    p = np.array([13.5, 15.0, 16.5, 18.0, 19.5, 20.25, 21.0]) * 1e6
    y = np.array([9.0, 8.0, 7.0, 6.0, 5.0, 4.0, 4.2])
    v = judge_minimum(p, y, 21e6, 0.5, scale=1e-6, unit="MPa")  # 21 MPa ties 20.25 MPa
    assert v.verdict == AT_EDGE
    assert "high end of the range (21 MPa)" in v.reason and "20.25 MPa" in v.reason
    assert "low end" not in v.reason
