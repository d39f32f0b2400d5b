"""The paper audit (hydrocli.report.claims): the consistency computations against hand
calculations, one row per numbered equation, table and figure, the section and its files."""

from __future__ import annotations

import json
import math
import re
import shutil

import numpy as np
import pytest

from hydrocli import manifest, paper, report
from hydrocli.report import claims, paper_maths

PAPER_TEXT_COUNTS = {"Eq.": 24, "Table": 4, "Fig.": 18}


# --------------------------------------------------------------------------- hand calculations
def test_eq14_omega_m_by_hand():
    # 107.74 s^2 + 8.62e4 = 107.74 (s^2 + 800.07): omega_m = sqrt(800.07) = 28.286
    assert paper_maths.eq14_omega_m() == pytest.approx(28.286, abs=1e-3)
    # Eq. 15: 5.92e-2 s^2 + 3.26 -> omega_m^2 = 55.07 -> 7.421
    assert paper_maths.eq15_omega_m() == pytest.approx(7.421, abs=1e-3)


def test_eq14_denominator_s_coefficient_by_hand():
    # (s/0.277 + 1)(s^2/59536 + 1.64e-3 s + 1): s^1 = 1.64e-3 + 1/0.277 = 3.6117
    d = paper_maths.eq14_denominator()
    assert d[2] == pytest.approx(1.64e-3 + 3.610108, rel=1e-6)
    assert d[2] == pytest.approx(3.6117, abs=1e-4)
    assert d[1] == pytest.approx(1 / 59536 + 1.64e-3 / 0.277, rel=1e-9)  # 5.937e-3
    assert d[0] == pytest.approx(1 / (0.277 * 59536), rel=1e-9)  # 6.064e-5
    assert d[3] == 1.0


def test_poles_of_eq14_structure_and_of_printed_eq15():
    p14 = paper_maths.eq14_poles()
    # -omega_r, and omega_h = 244, xi = 1.64e-3 * 244 / 2 = 0.2001: -48.8 +- 239.1j
    assert np.min(np.abs(p14 + 0.277)) < 1e-9
    pair = p14[np.abs(p14.imag) > 1]
    assert np.allclose(np.abs(pair), 244.0, rtol=1e-9)
    assert np.allclose(pair.real, -0.2001 * 244.0, rtol=1e-3)
    p15 = paper_maths.eq15_poles()
    # the printed cubic 6.02e-5 s^3 + 5.92e-2 s^2 + 1.64e-3 s + 1: its roots multiply to -1/6.02e-5
    assert np.prod(p15).real == pytest.approx(-1 / 6.02e-5, rel=1e-9)
    assert np.sum(p15).real == pytest.approx(-5.92e-2 / 6.02e-5, rel=1e-9)  # about -983.4
    real = p15[np.abs(p15.imag) < 1e-9].real
    assert real == pytest.approx([-983.4], rel=1e-3)  # nothing like -0.277 or the 244 pair
    assert not np.any(np.isclose(p15, -0.277, atol=0.05))


def test_dc_gains_by_hand():
    assert paper_maths.eq15_dc_gain() == pytest.approx(3.26)
    assert paper_maths.eq14_dc_gain() == pytest.approx(3.78e-5 * 8.62e4)  # 3.258
    assert paper_maths.eq14_dc_gain() == pytest.approx(3.258, abs=1e-3)


def test_improvement_and_settling_difference_by_hand():
    assert paper_maths.improvement_percent() == pytest.approx(0.88 / 0.9 * 100)  # 97.78 %
    assert paper_maths.improvement_percent() == pytest.approx(97.78, abs=0.01)


def test_inlet_pressure_from_table1_by_hand():
    area = math.pi / 4 * (0.063**2 - 0.035**2)  # 2.1551e-3 m^2
    assert area == pytest.approx(2.1551e-3, rel=1e-4)
    assert paper_maths.inlet_pressure_table1() == pytest.approx(1e4 / area)  # 4.640 MPa
    assert paper_maths.inlet_pressure_table1() == pytest.approx(4.640e6, rel=1e-3)


def test_table4_column_c_by_hand():
    # C (K_ce) level 6.4 in runs 1, 6, 11, 16: 0.503 + 0.820 + 0.811 + 0.889 = 3.023
    K, k, R = paper_maths.table4_recomputed()["K_ce"]
    assert K[0] == pytest.approx(3.023)
    assert k[0] == pytest.approx(0.75575)
    # level means: 3.023, 2.867, 2.683, 2.718 (runs 4, 7, 10, 13: .704+.515+.700+.575 = 2.494)
    assert K[3] == pytest.approx(0.704 + 0.515 + 0.700 + 0.575)
    assert R == pytest.approx(0.75575 - 0.6235)  # 0.13225, printed 0.1265
    bad = paper_maths._table4_mismatches()
    assert all(b.startswith("C ") for b in bad) and len(bad) == 3  # K1, k1, R of column C


def test_eq16_hidden_range_by_hand():
    rng = paper_maths.eq16_hidden_range(4, 3)
    assert rng["printed"] == pytest.approx((math.sqrt(8), math.sqrt(17)))  # 2.83-4.12
    assert rng["common"] == pytest.approx((math.sqrt(7) + 1, math.sqrt(7) + 10))  # 3.65-12.65


def test_conventions_by_hand():
    assert paper_maths.sensor_gain_with_g0() == pytest.approx(10 / (1000 * 9.80665))  # 1.0197e-3
    ratio, eq4 = paper_maths.valve_coefficient_ratio(6e6, 1e6, 2e-4)
    assert ratio == pytest.approx(eq4) and eq4 == pytest.approx(2 * 5e6 / 2e-4)


# --------------------------------------------------------------------------- coverage
def test_every_numbered_equation_table_and_figure_has_a_row():
    places = " ; ".join(c.where for c in paper.CLAIMS)
    covered: dict[str, set[int]] = {k: set() for k in PAPER_TEXT_COUNTS}
    for kind in PAPER_TEXT_COUNTS:
        for m in re.finditer(re.escape(kind) + r"s? (\d+)(?:-(\d+))?", places):
            lo, hi = int(m.group(1)), int(m.group(2) or m.group(1))
            covered[kind] |= set(range(lo, hi + 1))
    covered["Fig."] |= {
        int(n)
        for m in re.finditer(r"Figs (\d+)-(\d+)", places)
        for n in range(int(m[1]), int(m[2]) + 1)
    }
    for kind, n in PAPER_TEXT_COUNTS.items():
        assert set(range(1, n + 1)) <= covered[kind], (kind, set(range(1, n + 1)) - covered[kind])
    assert sum("Conclusion" in c.where for c in paper.CLAIMS) >= 8
    assert sum("Abstract" in c.where for c in paper.CLAIMS) >= 6


def test_every_claim_has_a_check_and_every_check_a_claim():
    names = {c.check_name for c in paper.CLAIMS}
    assert names == set(claims.CHECKS)


def test_without_results_every_row_says_why():
    rows = claims.evaluate(claims.Evidence({}, {}))
    assert len(rows) == len(paper.CLAIMS)
    assert {r.verdict for r in rows} <= set(claims.VERDICTS)
    for r in rows:
        assert r.reason, r.key
    # the paper-only consistency checks do not need the run
    by = {r.key: r for r in rows}
    for key in ("eq15_expansion", "eq14_order", "table4_recomputed", "improvement_96"):
        assert by[key].verdict == claims.SELF, key
    assert "has not run" in by["fig3_optimum"].reason


# --------------------------------------------------------------------------- on a run
def _sweep_evidence(pressures, forces, iae, late) -> claims.Evidence:
    summed = {"iae": list(iae.sum(axis=1)), "late_mean_abs": list(late)}
    r = {"summed_error": summed, "fits": {}, "criterion": "iae", "degree": 3}
    return claims.Evidence(
        {"pressure_sweep": r},
        {
            "pressures": pressures,
            "forces": forces,
            "error/iae": iae,
            "unreachable": np.zeros(iae.shape),
        },
    )


def test_sweep_claims_read_the_per_force_errors():
    p = np.array(paper.value("sweep_pressures"))
    f = np.array([1e3, 2e3, 5e3, 1e4])
    scale = np.array([0.05, 0.05, 0.4, 0.7])  # fraction by which each force's error falls
    iae = np.array(
        [[10 * fj * (1 - s * i / 10) for fj, s in zip(f, scale, strict=True)] for i in range(11)]
    )
    late = 866.0 * np.exp(-(p - p[0]) / 2e5)
    rows = {r.key: r for r in claims.evaluate(_sweep_evidence(p, f, iae, late))}
    below = rows["fig2_no_effect_below_2kN"]
    assert below.verdict == claims.REPRODUCED
    assert "5 % at 1 kN" in below.measured and "70 % at 10 kN" in below.measured
    above = rows["no_change_above_6375"]
    # no artefact to simulate beyond the grid with: not testable, and it says why
    assert above.verdict == claims.UNTESTABLE and "beyond 6.375 MPa" in above.reason
    poly = rows["fig3_polynomial_minimum"]
    assert "degree-2 minimum" in poly.measured and "spurious" in poly.measured
    # a sweep that goes on above 6.375 MPa and levels off reproduces "no change"
    p2 = np.append(p, [7e6, 8e6])
    iae2 = np.vstack([iae, iae[-1], iae[-1]])
    rows2 = {
        r.key: r for r in claims.evaluate(_sweep_evidence(p2, f, iae2, np.append(late, [0, 0])))
    }
    assert rows2["no_change_above_6375"].verdict == claims.REPRODUCED


@pytest.fixture
def paper_report(quick_paper_report):
    """The session's paper-reference report of the quick run (read only) and its manifest."""
    m = manifest.load(quick_paper_report.manifest_path).with_output(quick_paper_report.out)
    return m, quick_paper_report.out


def test_report_has_the_errata_section_and_the_files(paper_report):
    m, out = paper_report
    html = (out / "report.html").read_text()
    md = (out / "report.md").read_text()
    for text in (html, md):
        assert "Errata and claims" in text
        assert "contradicted by the paper itself" in text
    assert 'href="#errata"' in html
    rows = json.loads((out / "claims.json").read_text())
    assert [r["key"] for r in rows] == [c.key for c in paper.CLAIMS]
    csv_lines = (out / "claims.csv").read_text().splitlines()
    assert csv_lines[0] == "key,where,claim,measured,verdict,reason"
    by = {r["key"]: r for r in rows}
    assert by["improvement_96"]["verdict"] == claims.SELF
    assert "97.8 %" in by["improvement_96"]["reason"]
    assert "4.640 MPa" in by["max_inlet_pressure"]["reason"]
    for mis in paper.MISPRINTS.values():
        assert mis.reason.split(";")[0][:40].replace("'", "&#x27;") in html


def test_claims_files_are_byte_reproducible_and_rewritten_when_missing(paper_report, tmp_path):
    m, shared = paper_report
    out = tmp_path / "out"
    shutil.copytree(shared, out)  # the session's copy is read only
    m = m.with_output(out)
    before = {n: (out / n).read_bytes() for n in ("claims.csv", "claims.json")}
    report.build(m, force=True)
    assert {n: (out / n).read_bytes() for n in before} == before
    (out / "claims.csv").unlink()
    built = report.build(m)
    assert built.rebuilt and (out / "claims.csv").read_bytes() == before["claims.csv"]
    assert not report.build(m).rebuilt  # and then left alone


def test_no_claims_without_the_paper_reference(quick_run):
    assert not (quick_run.out / "claims.csv").exists()
    assert "Errata" not in (quick_run.out / "report.md").read_text()
