"""Sizing stage: hand-checked numbers for the paper's bench."""

from __future__ import annotations

import math

import pytest

from hydrocli import manifest
from hydrocli.manifest import Bench
from hydrocli.stages import sizing
from tests.conftest import load_builtin


@pytest.fixture
def paper():
    m = manifest.load("paper")
    return sizing.size(m.stages["sizing"].requirements, m.bench)


def q(sized, name):
    return sized["quantities"][name][0]


def check(sized, name):
    return next(c for c in sized["checks"] if c["name"] == name)


def test_annulus_area_and_load_pressure(paper):
    # pi/4 (0.063^2 - 0.035^2) = 2.1551e-3 m^2 ; 10 kN / A_p = 4.640 MPa
    assert q(paper, "annulus_area") == pytest.approx(2.1551e-3, rel=1e-4)
    assert q(paper, "max_load_pressure") == pytest.approx(4.6401e6, rel=1e-4)
    assert q(paper, "required_supply_pressure") == pytest.approx(1.5 * 4.6401e6, rel=1e-4)


def test_two_thirds_rule_fails_honestly_at_6_mpa(paper):
    c = check(paper, "load_pressure_within_2/3_supply")
    assert not c["passed"]
    assert c["margin"] == pytest.approx(4e6 - 4.6401e6, rel=1e-3)


def test_pump_flow_at_motor_speed(paper):
    # 18 mL/rev * 1440 rpm = 25.92 L/min theoretical; x 0.92
    assert q(paper, "pump_flow_theoretical") * 60000 == pytest.approx(25.92, rel=1e-9)
    assert q(paper, "pump_flow") * 60000 == pytest.approx(25.92 * 0.92, rel=1e-9)


def test_valve_flow_at_actual_drop(paper):
    # drop at the design point: 6 MPa / 3 = 2 MPa -> 20 L/min sqrt(2/7) = 10.69 L/min
    assert q(paper, "valve_flow_at_drop") * 60000 == pytest.approx(20 * math.sqrt(2 / 7), rel=1e-9)


def test_natural_frequency_and_gains(paper):
    a = 2.1551e-3
    vt = 2 * (a * 0.1 + 1.13e-4)
    kh = 4 * 3e8 * a**2 / vt
    assert q(paper, "hydraulic_stiffness") == pytest.approx(kh, rel=1e-3)
    assert q(paper, "omega_h_with_load_spring") == pytest.approx(
        math.sqrt((kh + 1e6) / 159), rel=1e-3
    )
    assert q(paper, "sensor_gain") == pytest.approx(1e-3)
    assert q(paper, "amplifier_gain") == pytest.approx(0.81 / 24)


def test_pipe_barlow_and_velocity(paper):
    # t = p d / (2 sigma / S): p = max(6, 6.96) MPa, d = 16 mm, sigma = 410 MPa / 6
    assert q(paper, "pipe_wall_needed") == pytest.approx(
        6.9602e6 * 0.016 / (2 * 410e6 / 6), rel=1e-3
    )
    v = 25.92 * 0.92 / 60000 / (math.pi / 4 * 0.016**2)
    assert q(paper, "pipe_velocity") == pytest.approx(v, rel=1e-9)
    assert check(paper, "pipe_wall_holds_pressure")["passed"]


def test_iso_cylinder_is_chosen_when_none_given():
    bench = Bench.model_validate({"cylinder": {"bore": None, "rod": None}})
    req = sizing.Requirements()
    sized = sizing.size(req, bench)
    assert sized["cylinder_chosen"]
    bore, rod = q(sized, "bore"), q(sized, "rod")
    assert round(bore * 1e3) in sizing.ISO3320_BORES and round(rod * 1e3) in sizing.ISO3320_RODS
    assert check(sized, "load_pressure_within_2/3_supply")["passed"]
    # the next smaller ISO bore would not do
    smaller = sizing.ISO3320_BORES[sizing.ISO3320_BORES.index(round(bore * 1e3)) - 1]
    rod_s = min(sizing.ISO3320_RODS, key=lambda r: abs(r - 0.56 * smaller))
    assert 1e4 / (math.pi / 4 * ((smaller * 1e-3) ** 2 - (rod_s * 1e-3) ** 2)) > 2 / 3 * 6e6


def test_strict_makes_failed_check_an_error(cli, write_manifest):
    path = write_manifest()
    res = cli("sizing", str(path), "--strict")
    assert res.exit_code == 1 and "load_pressure_within_2/3_supply" in res.stderr
    assert (path.parent / "out" / "sizing.h5").exists()  # the artefact is still written


def test_sizing_writes_artefact_summary_and_figure(cli, write_manifest):
    path = write_manifest(load_builtin(only=("sizing",)))
    assert cli("sizing", str(path), "-q").exit_code == 0
    out = path.parent / "out"
    assert "FAIL" in (out / "sizing.md").read_text()
    assert (out / "figures" / "sizing" / "checks.png").stat().st_size > 10_000
