"""hydrocli.paper: the paper's numbers and misprints, checked against hand calculations; only
report/ reads it; no stage carries a paper value; the paper manifest states the paper's values
explicitly (no stage default stands in for them)."""

from __future__ import annotations

import ast
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from hydrocli import manifest, paper

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "hydrocli"


# --------------------------------------------------------------------------- contents
def test_sweep_has_the_papers_eleven_pressures():
    p = paper.value("sweep_pressures")
    assert len(p) == 11 and list(p) == sorted(p)
    assert p[0] == pytest.approx(4.246e6) and p[-1] == pytest.approx(6.375e6)
    assert paper.value("optimal_pressure") == 5.58e6
    assert paper.reference("optimal_pressure").unit == "Pa"


def test_sizing_and_gains():
    assert paper.value("rated_pressure") == 6e6 and paper.value("max_load") == 1e4
    assert paper.value("stroke") == 0.1
    assert (paper.value("max_inlet_pressure"), paper.value("max_working_pressure")) == (
        4.25e6,
        6.375e6,
    )
    assert paper.value("max_working_pressure") == pytest.approx(1.5 * 4.25e6)
    assert paper.value("amplifier_gain") == pytest.approx(0.81 / 24)  # Eq. 11 as printed
    assert paper.reference("sensor_gain").where == "Eq. 10"


def test_identification_and_control_numbers():
    assert (paper.value("fit_before_percent"), paper.value("fit_after_percent")) == (45.7, 78.4)
    assert (paper.value("K_q"), paper.value("omega_r")) == (3.78e-5, 0.277)
    assert paper.value("pid_gains") == (9.0, 0.9, 0.2)
    assert paper.value("bppid_final_gains") == (0.53, 0.49, 0.39)
    assert (paper.value("pid_settling_time"), paper.value("bppid_settling_time")) == (0.9, 0.02)
    assert paper.value("improvement_percent") == 96.0
    assert paper.value("bench_pid_settling_time") == 0.8
    assert paper.value("bench_bppid_settling_time") == 0.4
    assert paper.value("bench_step_force") == 5000.0


def test_every_reference_has_a_place_and_a_unit_field():
    for key, ref in paper.REFERENCES.items():
        assert ref.key == key and ref.where, key
        assert isinstance(ref.unit, str)
    with pytest.raises(KeyError, match="no 'nonsense'"):
        paper.value("nonsense")
    with pytest.raises(AttributeError):  # frozen
        paper.reference("K_q").value = 1.0  # type: ignore[misc]


def test_table3_has_16_balanced_runs_and_table4_follows_from_it_except_column_c():
    runs = paper.TABLE3
    assert len(runs) == 16 == paper.value("orthogonal_runs")
    assert [r.serial for r in runs] == list(range(1, 17))
    for col in range(5):  # L16(4^5): each level of each factor in 4 runs
        levels = [r.levels[col] for r in runs]
        assert sorted(levels.count(v) for v in set(levels)) == [4, 4, 4, 4]
    for col, name in enumerate(paper.FACTOR_LETTERS):
        _, K, k, R = paper.range_analysis(runs, col)
        K4, k4, R4 = paper.TABLE4[name]
        if name == "K_ce":
            assert K[0] == pytest.approx(3.023) and K4[0] == 3.0  # the misprint
            assert R == pytest.approx(0.13225) and R4 == 0.1265
            continue
        assert K == pytest.approx(K4, abs=1e-9) and k == pytest.approx(k4, abs=1e-9)
        assert R == pytest.approx(R4, abs=1e-9)
    assert paper.value("table4_ranking") == ("omega_r", "K_q", "K_ce", "K_sv", "omega_h")


# --------------------------------------------------------------------------- misprints
def test_every_misprint_has_its_corrected_value():
    for key, m in paper.MISPRINTS.items():
        assert m.key == key and m.where and m.reason
        assert m.kind in ("misprint", "inconsistency", "convention")
        if m.kind != "convention":
            assert m.corrected is not None and m.corrected != m.printed, key
    assert paper.misprint("amplifier_gain_convention").corrected is None  # not in the paper


def test_misprints_against_hand_calculations():
    e = paper.misprint("table2_E_level4")
    assert (e.printed, e.corrected) == (30.0, 304.0)
    assert max(r.levels[4] for r in paper.TABLE3) == 304  # Table 3 uses 304
    d = paper.misprint("table3_D_levels")
    assert d.printed == tuple(sorted({r.levels[3] for r in paper.TABLE3}))
    assert d.corrected == paper.TABLE2["omega_r"] == (0.168, 0.268, 0.368, 0.468)
    assert paper.misprint("table4_column_C").corrected == (3.023, 0.75575, 0.13225)
    # 10 kN on D = 63 mm, d = 35 mm: A = pi/4 (0.063^2 - 0.035^2) = 2.1551e-3 m^2
    inlet = paper.misprint("max_inlet_pressure")
    assert inlet.corrected == pytest.approx(1e4 / 2.1551e-3, rel=1e-4)  # 4.640 MPa
    assert "31.2 mm" in inlet.reason  # sqrt(0.063^2 - 4e4 / (pi 4.25e6)) = 31.2 mm
    assert paper.implied_rod(0.063, 1e4, 4.25e6) == pytest.approx(0.03119, abs=1e-5)
    assert paper.misprint("improvement_percent").corrected == pytest.approx(97.78, abs=0.01)
    num, den = paper.misprint("eq15").corrected
    assert num == pytest.approx((3.78e-5 * 107.74, 0.0, 3.78e-5 * 8.62e4))
    assert den[2] == pytest.approx(1 / 0.277 + 1.64e-3)  # 3.61, printed 1.64e-3
    assert den[0] == pytest.approx(1 / (0.277 * 59536))
    assert paper.misprint("eq15").printed[1][2] == 1.64e-3
    g = paper.misprint("sensor_gain_convention")
    assert g.corrected == pytest.approx(10 / (1000 * 9.80665))  # 1000 kg is 9.81 kN


def test_expand_eq14_is_the_product_of_its_factors():
    num, den = paper.expand_eq14(2.0, 0.5)
    assert num == (2 * 107.74, 0.0, 2 * 8.62e4)
    s = 3.0  # evaluate at s = 3
    poly = lambda c: sum(x * s ** (len(c) - 1 - i) for i, x in enumerate(c))  # noqa: E731
    assert poly(den) == pytest.approx((s / 0.5 + 1) * (s * s / 59536 + 1.64e-3 * s + 1))


# --------------------------------------------------------------------------- who reads it
def test_paper_module_is_light():
    code = (
        "import sys, hydrocli.paper; "
        "print(sorted(m for m in ('numpy', 'scipy') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def _imports_paper(tree: ast.AST, module: str) -> bool:
    """Whether the module (dotted name ``module``) imports hydrocli.paper in any form."""
    package = module.rsplit(".", 1)[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            if any(a.name == "hydrocli.paper" for a in node.names):
                return True
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolve against the module's package
                parts = package.split(".")
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join(parts + ([node.module] if node.module else []))
            if base == "hydrocli.paper" or (
                base == "hydrocli" and any(a.name == "paper" for a in node.names)
            ):
                return True
    return False


def test_only_report_imports_the_paper_module():
    readers = []
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(ROOT).with_suffix("")
        module = ".".join(rel.parts)
        if _imports_paper(ast.parse(path.read_text(encoding="utf-8")), module):
            readers.append(module)
    outside = [m for m in readers if not m.startswith(("hydrocli.report.", "hydrocli.paper."))]
    assert not outside, f"only hydrocli.report may import hydrocli.paper: {outside}"
    assert "hydrocli.report.paper_rows" in readers  # the scan does find imports


def test_the_ast_scan_catches_every_spelling():
    for src in (
        "import hydrocli.paper",
        "from hydrocli import paper",
        "from hydrocli.paper import value",
        "from .. import paper",
        "from ..paper import REFERENCES",
    ):
        assert _imports_paper(ast.parse(src), "hydrocli.stages.sizing"), src
    assert not _imports_paper(ast.parse("from hydrocli import units"), "hydrocli.stages.x")


#: Numbers distinctive of the paper (printed results and constants no bench derives).
DISTINCTIVE = (
    r"5\.58",
    r"78\.4",
    r"45\.7",
    r"0\.277",
    r"3\.78e-5",
    r"6\.375",
    r"4\.25\b",
    r"4\.246",
    r"0\.11825",
    r"0\.1265",
    r"Table 1 says",
    r"(?i)\bpaper",
)


def test_no_paper_value_or_wording_in_stage_code():
    hits = []
    for path in sorted((PACKAGE / "stages").rglob("*.py")):
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            hits += [f"{path.name}:{n}: {line.strip()}" for p in DISTINCTIVE if re.search(p, line)]
    assert not hits, "\n".join(hits)


# --------------------------------------------------------------------------- the manifests
def test_paper_manifest_asks_for_the_paper_and_states_its_values():
    m = manifest.load("paper")
    assert m.model.reference == "paper"
    assert manifest.load("quick").model.reference is None
    st = m.stages
    req = st["sizing"].requirements
    assert (req.max_load, req.rated_pressure, req.stroke) == (
        paper.value("max_load"),
        paper.value("rated_pressure"),
        paper.value("stroke"),
    )
    assert (req.pipe_inner_diameter, req.pipe_wall) == (
        paper.value("pressure_line_inner_diameter"),
        paper.value("pressure_line_wall"),
    )
    assert st["pressure_sweep"].pressures == pytest.approx(list(paper.value("sweep_pressures")))
    for name, levels in paper.TABLE2.items():
        f = st["orthogonal"].factors[name]
        if f.levels is not None:
            assert [float(v) for v in f.levels] == list(levels)
        else:  # the paper's spread relative to its level 2
            assert f.scale == pytest.approx([v / levels[1] for v in levels], abs=1e-4)
    dg = st["datagen"]
    assert dg.excitation.n_steps == paper.value("datagen_steps")
    assert (dg.duration, dg.sample_time) == (
        paper.value("datagen_duration"),
        paper.value("datagen_sample_time"),
    )
    ident = st["identify"]
    assert (ident.estimation.start, ident.estimation.stop) == paper.value("estimation_window")
    assert (ident.validation.start, ident.validation.stop) == paper.value("validation_window")
    c = m.controller
    assert (c.kp, c.ki, c.kd) == paper.value("pid_gains")
    assert st["tune"].bppid.hidden == paper.value("bppid_hidden")
    assert paper.value("bench_step_force") in [s.force for s in st["bench"].profile]
    assert math.isclose(m.bench.sensor.gain, paper.value("sensor_gain"))
