"""Issue 25, item 1: the study's PID designed from the bench, a manifest PID checked on it."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from conftest import PAPER_GAINS

import hydrocli.stages  # noqa: F401  (registers the stages for manifest.load)
from hydrocli import manifest
from hydrocli.control.design import loop_margins
from hydrocli.control.margin_design import MarginTargets, NoDesign, check_margins, design_pid
from hydrocli.control.pid import PID
from hydrocli.errors import InputError
from hydrocli.manifest import ControllerConfig
from hydrocli.plant.linear import from_physical
from hydrocli.stages import physics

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
    ok, m = check_margins(model, PID(10.0, 6e-4, 0.0, 1e-3, 10.0), 20.0, 6.0)
    assert ok and m["phase_margin_deg"] > 30
    # stable, but 4.3 dB and 11 deg: rings for many periods -- refused
    bad, m = check_margins(model, PID(30.0, 1.8e-3, 0.0, 1e-3, 10.0), 20.0, 6.0)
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
