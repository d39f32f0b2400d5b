"""Issue 25, item 1: the study's PID designed from the bench, a manifest PID checked on it."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from conftest import PAPER_GAINS

from hydrocli import artefacts, manifest
from hydrocli.control.design import loop_margins
from hydrocli.control.margin_design import MarginTargets, NoDesign, check_margins, design_pid
from hydrocli.control.pid import PID
from hydrocli.errors import InputError
from hydrocli.manifest import ControllerConfig
from hydrocli.plant.linear import from_physical
from hydrocli.stages import physics
from hydrocli.stages.base import StageContext
from hydrocli.stages.tune import stage as tune

DATA = Path(__file__).parent / "data"
RIGS = ("bench_press.yaml", "bench_miniature.yaml", "bench_long_hose.yaml")


def _rig(name: str) -> manifest.Manifest:
    return manifest.load(DATA / name)


def test_a_controller_section_without_gains_is_designed_and_the_paper_states_its_pid():
    assert ControllerConfig().designed and ControllerConfig().output_limit is None
    for name in ("paper", "quick"):
        c = manifest.load(name).controller
        assert (c.kp, c.ki, c.kd) == (9.0, 0.9, 0.2) and not c.designed


def test_gains_come_all_three_or_none():
    with pytest.raises(ValueError, match="kp, ki and kd together"):
        ControllerConfig(kp=1.0)


@pytest.mark.parametrize("name", RIGS)
def test_the_rigs_get_a_pid_with_the_stated_margins(name):
    m = _rig(name)
    assert "controller" not in yaml.safe_load((DATA / name).read_text())
    pid, record = physics.study_controller(m.controller, m.bench)
    assert record["source"] == "designed"
    model = from_physical(physics.plant_params(m.bench), valve_lag=True)
    exact = loop_margins(model, PID.from_settings(pid))
    assert exact["stable"]
    assert exact["phase_margin_deg"] >= 50.0 - 1e-6
    assert exact["gain_margin_db"] is None or exact["gain_margin_db"] >= 8.0 - 1e-6
    limit, _ = physics.command_limit(m.controller, m.bench)
    assert pid.output_limit == limit == pytest.approx(10.0)  # i_max / K_a of these amplifiers
    ref = physics.reference_force(m.bench) * m.bench.sensor.gain
    assert (pid.kp + pid.kd) * ref <= limit * (1 + 1e-9)  # the first sample stays in range
    assert "designed from the bench" in record["summary"] and "phase margin" in record["summary"]


@pytest.mark.parametrize("name", ["bench_press.yaml", "bench_miniature.yaml"])
def test_the_papers_pid_on_a_bench_it_destabilises_is_refused_naming_its_margins(name):
    m = _rig(name)
    with pytest.raises(InputError, match="the manifest's PID") as err:
        physics.study_controller(ControllerConfig(**PAPER_GAINS), m.bench)
    msg = str(err.value)
    assert "\n" not in msg and ("unstable" in msg or "phase margin" in msg)
    assert "needs phase margin >= 20 deg and gain margin >= 6 dB" in msg


def test_the_papers_pid_on_the_paper_bench_passes_the_acceptance_margins():
    m = manifest.load("quick")
    pid, record = physics.study_controller(m.controller, m.bench)
    assert record["source"] == "manifest" and (pid.kp, pid.ki, pid.kd) == (9.0, 0.9, 0.2)
    assert record["margins"]["phase_margin_deg"] == pytest.approx(26.3, abs=0.1)


def test_check_margins_fails_a_poorly_damped_loop():
    model = from_physical(physics.plant_params(_rig("bench_long_hose.yaml").bench), valve_lag=True)
    ok, m = check_margins(model, PID(5.0, 3e-4, 0.0, 1e-3, 10.0), 20.0, 6.0)
    assert ok and m["phase_margin_deg"] > 30
    # stable, but 3.3 dB and 8.6 deg: rings for many periods -- refused
    bad, m = check_margins(model, PID(20.0, 1.2e-3, 0.0, 1e-3, 10.0), 20.0, 6.0)
    assert m["stable"] and not bad and m["phase_margin_deg"] < 20


def test_a_manifest_output_limit_beyond_the_valve_is_clamped_and_a_failed_check():
    m = _rig("bench_press.yaml")
    pid, record = physics.study_controller(ControllerConfig(output_limit=24.0), m.bench)
    assert pid.output_limit == pytest.approx(10.0)
    (c,) = record["checks"]
    assert c["name"] == "controller_output_within_valve_limit" and not c["passed"]
    assert "clamps" in c["message"]
    _, ok = physics.study_controller(ControllerConfig(output_limit=8.0), m.bench)
    assert ok["checks"][0]["passed"] and ok["output_limit"] == 8.0


def test_no_design_meeting_the_targets_is_one_line():
    m = _rig("bench_press.yaml")
    model = from_physical(physics.plant_params(m.bench), valve_lag=True)
    with pytest.raises(NoDesign, match="no searched PID"):
        design_pid(model, 1e-3, MarginTargets(89.0, 40.0, 1e-6, 10.0, 10.0))
    strict = ControllerConfig(
        design={"phase_margin": 89.0, "gain_margin": 40.0, "noise_gain_max": 1e-6}
    )
    with pytest.raises(InputError, match="no PID designed from the bench"):
        physics.study_controller(strict, m.bench)


def test_cli_stops_a_stage_before_it_simulates_with_an_unstable_manifest_pid(cli, tmp_path):
    doc = yaml.safe_load((DATA / "bench_press.yaml").read_text())
    doc["controller"] = dict(PAPER_GAINS)
    doc["output"] = "out"
    path = tmp_path / "press.yaml"
    path.write_text(yaml.safe_dump(doc))
    res = cli("orthogonal", str(path))
    assert res.exit_code == 2
    assert "the manifest's PID" in res.stderr and "Traceback" not in res.output
    assert not (tmp_path / "out" / "orthogonal.h5").exists()


# --------------------------------------------------------------------------- bad benches
def test_a_relief_set_above_its_own_maximum_is_refused(cli, tmp_path):
    """Issue 25: 40 MPa on a 35 MPa relief valve ran with exit 0."""
    doc = yaml.safe_load((DATA / "bench_press.yaml").read_text())
    doc["bench"]["relief"]["pressure"] = "40 MPa"
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(doc))
    res = cli("validate", str(path))
    assert res.exit_code == 2 and "Traceback" not in res.output
    assert (
        "bench.relief" in res.stderr and "above the valve's own max_pressure 35 MPa" in res.stderr
    )


def test_a_relief_above_the_cylinder_rating_is_refused():
    with pytest.raises(ValueError, match="above cylinder.rated_pressure 16 MPa"):
        manifest.Bench.model_validate(
            {
                "cylinder": {"rated_pressure": "16 MPa"},
                "relief": {"pressure": "21 MPa", "max_pressure": "31.5 MPa"},
            }
        )


def test_the_ceiling_is_the_least_rating_and_a_run_above_it_is_flagged():
    """Issue 26.3: an 80/45 mm bench ran at 29.9 MPa on a 21 MPa relief, a motor short."""
    bench = manifest.Bench.model_validate(
        {
            "cylinder": {"bore": "80 mm", "rod": "45 mm", "rated_pressure": "25 MPa"},
            "relief": {"pressure": "21 MPa", "max_pressure": "31.5 MPa"},
            "pump": {
                "displacement": "40 mL/rev",
                "motor_speed": "1450 rpm",
                "motor_power": "22 kW",
            },
        }
    )
    ceiling, rule = physics.pressure_ceiling(bench)
    q_th = 40e-6 * 1450 / 60
    assert ceiling == pytest.approx(22e3 * 0.9 / q_th) and "motor" in rule  # 20.5 MPa
    c = physics.rating_check(bench, 29.9e6, "the operating pressure")
    assert not c["passed"] and "as the manifest asks" in c["message"]
    assert physics.rating_check(bench, 20e6, "the operating pressure")["passed"]


# --------------------------------------------------------------------------- valve limits
def test_tune_and_the_bench_agree_on_a_saturating_step(cli, tmp_path):
    """Issue 25, item 3: tune clamps where the valve does (before: 14.8 % vs 20.5 %)."""
    res = cli("run-all", str(DATA / "saturating_step.yaml"), "-q", "-o", str(tmp_path / "o"))
    assert res.exit_code == 0, res.output
    bench = artefacts.read(tmp_path / "o" / "bench.h5").results
    predicted = bench["predicted"]["pid"]["model"]
    assert predicted["control_peak"] == pytest.approx(10.0)  # the step saturates the valve
    measured = bench["table"][0]["overshoot"]
    assert measured > 5.0 and abs(measured - predicted["overshoot"]) <= 5.0
    checks = {c["name"]: c for c in bench["checks"]}
    assert checks["pid_overshoot_vs_tune"]["passed"]
    assert not checks["controller_output_within_valve_limit"]["passed"]


# --------------------------------------------------------------------------- BP-PID learning
def test_learning_that_makes_a_scenario_worse_is_a_failed_check_naming_it():
    """Issue 25, item 6: learning 52 % worse on the miniature's half-range step, unchecked."""
    m = _rig("bench_miniature.yaml")
    pid, _ = physics.study_controller(m.controller, m.bench)
    params = tune.Params.model_validate(
        {
            "model": "nominal",
            "duration": "0.3 s",
            "controllers": ["pid", "bppid"],
            "bppid": {"credit_seeds": 2},
            "optimiser": {"maxiter": 2, "popsize": 3},
            "scenarios": [{"name": "unit_step"}, {"name": "half", "force": "2.5 kN"}],
        }
    )
    r = tune.run(params, StageContext("tune", m.bench, pid, 3)).results
    half = r["bppid_learning"]["half"]["improvement_percent"]
    c = next(c for c in r["checks"] if c["name"] == "bppid_learning_half")
    assert half < -10.0 and not c["passed"] and "scenario half" in c["message"]
    assert f"{-half:.3g} % worse" in c["message"]
    assert "bppid_learning_half" in r["checks_failed"]
    lenient = params.model_copy(
        update={"bppid": params.bppid.model_copy(update={"max_learning_loss": 1000.0})}
    )
    r2 = tune.run(lenient, StageContext("tune", m.bench, pid, 3)).results
    assert next(c for c in r2["checks"] if c["name"] == "bppid_learning_half")["passed"]
