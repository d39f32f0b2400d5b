"""The claims rechecked against the paper's own text and numbers (issue 23): verdicts that
could only be "reproduced" by construction, verdicts too harsh or mislabelled, and the claims
that were missing."""

from __future__ import annotations

import pytest

from hydrocli import paper
from hydrocli.report import claims, paper_maths

IDENTIFY = {
    "initial": "estimated",
    "fit_percent_final": {"validation": {"estimated": 63.3}},
    "fit_percent": {"plain_tf": {"validation": {"estimated": 64.0}}},
    "dc_gain": 1.66,
    "structure": "Eq. 13",
    "model": {"K_a": 1.0, "K_sv": 1.0, "K_q": 1.0, "K_ce": 1.0, "A_p": 1.0, "K_fF": 1.66},
    "audit": {
        "dc_gain": {"linearisation": 3.3, "model": 1.66, "ratio": 0.5},
        "record": {"estimation_window": 5.0, "slowest_time_constant": 13.4},
    },
    "checks": [
        {"name": "validation_fit", "limit": 70.0, "passed": False},
        {"name": "dc_gain_factor", "passed": False},
    ],
}


@pytest.fixture(scope="module")
def rows():
    ev = claims.Evidence(
        {
            "identify": IDENTIFY,
            "orthogonal": {"selected": ["K_sv", "omega_r"], "ranking": ["omega_r", "K_sv"]},
            "sizing": {"sensor_gain": 1e-3},
        },
        {},
    )
    return {r.key: r for r in claims.evaluate(ev)}


def test_a_formula_compared_with_itself_is_not_testable(rows):
    assert rows["eq12_13_system_model"].verdict == claims.UNTESTABLE
    assert "cannot fail" in rows["eq12_13_system_model"].reason


def test_eq8_gain_is_contradicted_by_the_papers_own_eq7_and_eq12(rows):
    r = rows["eq8_cylinder_tf"]
    assert r.verdict == claims.SELF and "K_q A_p^2" in r.reason and "N/m" in r.reason


def test_accurate_model_uses_the_stages_own_threshold(rows):
    r = rows["accurate_model"]
    assert r.verdict == claims.DIFFERS and "70 %" in r.reason  # 63.3 % < 70 %


def test_eq10_is_a_convention_not_a_contradiction(rows):
    r = rows["eq10_sensor_gain"]
    assert r.verdict == claims.UNTESTABLE and "+2 %" in r.reason and "g = 10" in r.reason


def test_eq15_gain_is_compared_with_the_truth_when_the_audit_rejects_the_identified_one(rows):
    r = rows["eq15_dc_gain"]
    assert "linearisation 3.3" in r.measured and "rejected" in r.measured
    assert r.verdict == claims.REPRODUCED  # 3.3 is within 5 % of Eq. 15's 3.26


def test_identified_parameters_compare_the_gain_as_one_class(rows):
    r = rows["identified_parameters"]  # K_sv + omega_r against the paper's K_q + omega_r
    assert r.verdict == claims.REPRODUCED and "product" in r.reason


def test_missing_claims_are_there_with_the_papers_own_numbers(rows):
    assert paper_maths.optimum_load_limit() == pytest.approx(3.72e6)
    assert paper_maths.bench_improvement_percent() == pytest.approx(50.0)
    tau, ratio = paper_maths.omega_r_window_ratio()
    assert tau == pytest.approx(3.61, abs=0.01) and ratio == pytest.approx(1.385, abs=1e-3)
    assert paper_maths.nyquist_over_omega_h() == pytest.approx(1.2875, abs=1e-4)
    for key, text in (
        ("optimum_vs_load_rule", "3.720 MPa"),
        ("bench_improvement", "50 %"),
        ("eq22_supervised", "supervised"),
        ("omega_r_window", "3.61 s"),
        ("sampling_nyquist", "1.29 x"),
    ):
        assert rows[key].verdict == claims.SELF, key
        assert text in rows[key].reason, (key, rows[key].reason)
    assert "this run: estimation window 5 s" in rows["omega_r_window"].measured
    assert {c.key for c in paper.CLAIMS} >= {"optimum_vs_load_rule", "bench_improvement"}
