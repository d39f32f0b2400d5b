"""Sizing stage: hand-checked numbers for the paper's bench."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import pytest

from hydrocli import manifest
from hydrocli.manifest import Bench
from hydrocli.stages.sizing import stage as sizing
from hydrocli.stages.sizing.figures import figures as sizing_figures
from tests.conftest import load_builtin

DATA = Path(__file__).parent / "data"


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


def test_valve_flow_at_the_real_drop_fails_the_paper_bench(paper):
    # at the max load the valve is left p_s - p_L = 6 - 10 kN / 2.1551e-3 m^2 = 1.3599 MPa;
    # q = q_N sqrt(dp / dp_N) = 20 L/min sqrt(1.3599 / 7) = 8.815 L/min, against the
    # demand A_p v = 2.1551e-3 m^2 x 0.08 m/s = 10.345 L/min: the check fails
    dp = 6e6 - 1e4 / (math.pi / 4 * (0.063**2 - 0.035**2))
    assert q(paper, "valve_pressure_drop") == pytest.approx(dp, rel=1e-12)
    assert dp == pytest.approx(1.3599e6, rel=1e-4)
    assert q(paper, "valve_flow_at_drop") * 60000 == pytest.approx(8.815, abs=5e-4)
    c = check(paper, "valve_flow_covers_demand")
    assert not c["passed"]
    assert c["value"] * 60000 == pytest.approx(8.815, abs=5e-4)
    assert c["limit"] * 60000 == pytest.approx(10.345, abs=5e-4)
    assert "8.815 L/min" in c["message"] and "10.34 L/min" in c["message"]


def test_valve_flow_at_drop_hand_values():
    assert sizing.valve_flow_at_drop(20.0, 7e6, 7e6) == 20.0
    assert sizing.valve_flow_at_drop(20.0, 7e6, 1.75e6) == pytest.approx(10.0)  # sqrt(1/4)
    assert sizing.valve_flow_at_drop(20.0, 7e6, -1e6) == 0.0  # p_L above p_s: no flow


def test_motor_power_counts_volumetric_efficiency_once(paper):
    # P = p Q_th / eta_m with p = max(6, 4.6401 x 1.5) MPa = 6.9602 MPa, Q_th = 18 mL x 24 /s
    # = 4.32e-4 m^3/s, eta_m = 0.9 -> 3.341 kW (the old p Q_th / (eta_v eta_m) gave 3.631)
    assert sizing.motor_power_needed(6.9602e6, 4.32e-4, 0.9) == pytest.approx(3341.0, abs=0.5)
    assert q(paper, "motor_power_needed") == pytest.approx(3340.9, abs=0.5)
    # the same as the delivered hydraulic power over the total efficiency
    p, q_th, ev, em = 6.9602e6, 4.32e-4, 0.92, 0.9
    assert sizing.motor_power_needed(p, q_th, em) == pytest.approx(p * (ev * q_th) / (ev * em))


def test_unset_requirements_come_from_the_bench():
    bench = Bench.model_validate(
        {"sensor": {"range": 5e3}, "relief": {"pressure": 10e6}, "cylinder": {"stroke": 0.05}}
    )
    sized = sizing.size(sizing.Requirements(), bench)
    req = sized["requirements"]
    assert req["max_load"] == {"value": 5e3, "unit": "N", "from": "bench.sensor.range"}
    assert req["rated_pressure"]["value"] == 10e6
    assert req["stroke"]["from"] == "bench.cylinder.stroke"
    # the speed is what the pump delivers over A_p (18 mL/rev x 1440 rpm x 0.92), not what
    # the valve gives: the valve is checked against the power unit, never against itself
    a = math.pi / 4 * (0.063**2 - 0.035**2)
    v = 25.92 / 60000 * 0.92 / a
    assert req["max_piston_speed"]["value"] == pytest.approx(v, rel=1e-12)
    assert req["max_piston_speed"]["from"] == "the pump's delivered flow / A_p"
    assert "valve_flow_covers_demand" in {c["name"] for c in sized["checks"]}


def test_a_tiny_valve_on_a_press_is_flagged():
    """Issue 25: a 2.5 L/min valve on the 160 mm press, requirements from the bench."""
    press = manifest.load(DATA / "bench_press.yaml").bench
    tiny = press.model_copy(
        update={"valve": press.valve.model_copy(update={"rated_flow": 2.5 / 60000})}
    )
    failed = {
        c["name"] for c in sizing.size(sizing.Requirements(), tiny)["checks"] if not c["passed"]
    }
    assert "valve_flow_covers_demand" in failed
    ok = {c["name"] for c in sizing.size(sizing.Requirements(), press)["checks"] if not c["passed"]}
    assert "valve_flow_covers_demand" not in ok


def test_no_drop_left_across_the_valve_is_a_failed_check_not_a_pass():
    """Issue 26.3: 'valve drop p_s - p_L at max load -8.103 MPa' was printed and passed."""
    bench = Bench.model_validate({"sensor": {"range": 30e3}})
    sized = sizing.size(sizing.Requirements(max_load=30e3), bench)
    c = check(sized, "valve_drop_positive_at_max_load")
    assert not c["passed"] and c["value"] < 0 and "no drop" in c["message"]
    assert not check(sized, "valve_flow_covers_demand")["passed"]  # 18.5 vs the pump's 23.8
    assert q(sized, "flow_demand") > 0


def test_valve_bandwidth_against_the_force_bandwidth_asked():
    """The valve makers' rule against what the force loop must follow, not against the load
    resonance (a position-servo rule that failed on every shipped force bench)."""
    slow = Bench.model_validate({"valve": {"time_constant": "10 ms"}})
    sized = sizing.size(sizing.Requirements(force_bandwidth="10 Hz"), slow)
    c = check(sized, "valve_bandwidth_covers_force_bandwidth")
    # 1.4 / 10 ms = 140 rad/s against 3 x 2 pi 10 Hz = 188.5 rad/s
    assert not c["passed"] and c["value"] == pytest.approx(140.0)
    assert c["limit"] == pytest.approx(188.5, rel=1e-3) and "10 Hz" in c["message"]
    assert q(sized, "force_bandwidth_valve_allows") == pytest.approx(140 / 3 / (2 * math.pi))
    assert sized["requirements"]["force_bandwidth"]["from"] == "manifest"
    ok = sizing.size(sizing.Requirements(force_bandwidth="5 Hz"), slow)
    assert check(ok, "valve_bandwidth_covers_force_bandwidth")["passed"]  # 140 >= 94.2


def test_no_bandwidth_asked_no_bandwidth_check_but_what_the_valve_allows(paper):
    names = {c["name"] for c in paper["checks"]}
    assert "valve_bandwidth_covers_force_bandwidth" not in names
    gain_only = Bench.model_validate({"valve": {"time_constant": 0}})
    sized = sizing.size(sizing.Requirements(), gain_only)
    assert "force_bandwidth_valve_allows" not in sized["quantities"]


def test_every_check_carries_a_message(paper):
    for c in paper["checks"]:
        assert c["message"] and set(c) >= {"name", "value", "limit", "unit", "kind", "margin"}


def test_load_beyond_the_rated_pressure_fails_visibly():
    bench = Bench.model_validate({"sensor": {"range": 20e3}})
    sized = sizing.size(sizing.Requirements(max_load=20e3), bench)
    failed = {c["name"] for c in sized["checks"] if not c["passed"]}
    # 20 kN / 2.1551e-3 m^2 = 9.28 MPa > 6 MPa: not reachable; the valve has no drop left
    assert {"force_reachable_at_rated_pressure", "load_pressure_within_2/3_supply"} <= failed
    assert q(sized, "valve_flow_at_drop") == 0.0


def test_no_iso_bore_is_a_one_line_input_error():
    from hydrocli.errors import InputError

    bench = Bench.model_validate({"cylinder": {"bore": None, "rod": None}})
    with pytest.raises(InputError, match=r"requirements.max_load 100000 kN .* no ISO 3320"):
        sizing.size(sizing.Requirements(max_load=1e8), bench)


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


def test_impossible_requirement_exits_2_in_one_line(cli, write_manifest):
    data = load_builtin(only=("sizing",))
    data["bench"]["cylinder"].update({"bore": None, "rod": None})
    data["stages"]["sizing"]["requirements"]["max_load"] = "100 MN"
    res = cli("sizing", str(write_manifest(data)), "-q")
    assert res.exit_code == 2
    assert "requirements.max_load" in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_a_check_against_a_zero_limit_is_labelled_not_drawn_as_zero_margin(paper):
    """The valve's drop must be > 0 Pa: its margin has no size relative to 0, so the chart
    says whether it passes instead of showing "+0 %" beside a passing check."""
    results = {**paper, "bore": 0.063, "rod": 0.035, "max_load_pressure": 4.64e6}
    fig = sizing_figures(SimpleNamespace(results=results))["checks"]
    texts = {t.get_text() for t in fig.axes[0].texts}
    assert "passes (limit 0)" in texts
    names = [c["name"] for c in paper["checks"]]
    assert paper["checks"][names.index("valve_drop_positive_at_max_load")]["limit"] == 0
