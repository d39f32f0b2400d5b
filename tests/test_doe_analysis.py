"""Range analysis and ANOVA against values worked out by hand on a small design."""

from __future__ import annotations

import numpy as np
import pytest

from hydrocli.doe import analysis, arrays

# L4(2^3), factors A, B in columns 1-2 (column 3 left as error), response by hand:
#   run  A B  y
#    1   0 0  1
#    2   0 1  3
#    3   1 0  5
#    4   1 1  11
L4 = arrays.get("L4(2^3)").table
Y = np.array([1.0, 3.0, 5.0, 11.0])


def test_l4_layout_is_the_standard_one():
    assert L4[:, :2].tolist() == [[0, 0], [0, 1], [1, 0], [1, 1]]


def test_range_analysis_by_hand():
    ra = analysis.range_analysis(L4[:, :2], Y, ["A", "B"])
    # K: A1 = 1+3 = 4, A2 = 5+11 = 16; B1 = 1+5 = 6, B2 = 3+11 = 14
    np.testing.assert_allclose(ra.K, [[4, 16], [6, 14]])
    np.testing.assert_allclose(ra.k, [[2, 8], [3, 7]])
    np.testing.assert_allclose(ra.R, [6, 4])
    assert ra.best.tolist() == [1, 1]
    assert ra.ranking == ["A", "B"]
    assert analysis.range_analysis(L4[:, :2], Y, ["A", "B"], goal="max").best.tolist() == [2, 2]


def test_anova_by_hand_with_error_column():
    an = analysis.anova(L4[:, :2], Y, ["A", "B"], pool=0)
    # grand mean 5; SS_T = 16+4+0+36 = 56; SS_A = 2*(2-5)^2+2*(8-5)^2 = 36; SS_B = 16
    # SS_e = 56-36-16 = 4 on 1 dof (the empty third column = the AxB interaction)
    assert an.SS_total == pytest.approx(56)
    np.testing.assert_allclose(an.SS, [36, 16])
    assert an.SS_error == pytest.approx(4) and an.dof_error == 1
    np.testing.assert_allclose(an.F, [9, 4])
    np.testing.assert_allclose(an.contribution, [100 * 36 / 56, 100 * 16 / 56])
    from scipy import stats

    assert an.p[0] == pytest.approx(stats.f.sf(9, 1, 1))
    assert an.pooled == []


def test_auto_pooling_when_no_error_column():
    an = analysis.anova(L4, Y, ["A", "B", "C"])
    # column C (= AxB) carries SS 4: the weakest, pooled as the error
    assert an.pooled == ["C"]
    assert an.dof_error == 1 and an.SS_error == pytest.approx(4)
    assert np.isnan(an.F[2]) and an.F[0] == pytest.approx(9)


def test_pool_by_name_and_count():
    an = analysis.anova(L4, Y, ["A", "B", "C"], pool=["B", "C"])
    assert an.pooled == ["B", "C"] and an.SS_error == pytest.approx(20) and an.dof_error == 2
    assert analysis.anova(L4, Y, ["A", "B", "C"], pool=2).pooled == ["C", "B"]
    with pytest.raises(ValueError, match="at least one"):
        analysis.anova(L4, Y, ["A", "B", "C"], pool=["A", "B", "C"])


def test_nan_runs_are_left_out_of_range_analysis_and_refused_by_anova():
    y = Y.copy()
    y[3] = np.nan
    ra = analysis.range_analysis(L4[:, :2], y, ["A", "B"])
    np.testing.assert_allclose(ra.k, [[2, 5], [3, 3]])
    assert ra.n.tolist() == [[2, 1], [2, 1]]
    with pytest.raises(ValueError, match="finite"):
        analysis.anova(L4[:, :2], y, ["A", "B"])


def test_anova_refuses_more_factor_dof_than_runs():
    with pytest.raises(ValueError, match="degrees of freedom"):
        analysis.anova(L4[:3], Y[:3], ["A", "B", "C"])
