"""Datagen's experiment from the bench (issue 14 item 2, issue 13 item 1): the rules, and the
stage's derived defaults, record_rules and checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import PAPER_GAINS

from hydrocli.control.pid import PID
from hydrocli.ident import design as ed
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.plant.linear import linearise
from hydrocli.stages.base import StageContext
from hydrocli.stages.datagen import design as dg_design
from hydrocli.stages.datagen import stage as datagen
from hydrocli.stages.physics import from_bench


def facts(force=0.0):
    plant = from_bench(Bench())
    return ed.plant_facts(
        linearise(plant, None, force / plant.A_p),
        PID.from_settings(ControllerConfig(**PAPER_GAINS)),
    )


def test_rules_follow_the_plant():
    f = facts()
    c, s = ControllerConfig(**PAPER_GAINS), Bench().sensor
    d = ed.design(f, c.sample_time, s.range, s.gain, "open_loop", c.kp, c.output_limit)
    assert d.duration >= ed.RECORD_FACTOR * f.slowest_time_constant
    assert d.duration < ed.RECORD_FACTOR * f.slowest_time_constant + 1
    assert math.pi / d.sample_time >= ed.NYQUIST_FACTOR * f.crossover
    assert ed.hold_band_edge(d.hold) >= ed.BAND_FACTOR * f.crossover
    assert round(d.hold / c.sample_time) * c.sample_time == pytest.approx(d.hold)
    assert d.low == -d.high and 0 < d.high <= c.output_limit


def test_closed_loop_levels_respect_the_first_sample_kick():
    c, s = ControllerConfig(**PAPER_GAINS), Bench().sensor
    d = ed.design(facts(), c.sample_time, s.range, s.gain, "closed_loop", 100.0, c.output_limit)
    assert (d.high - d.low) * 100.0 * s.gain <= c.output_limit + 1e-9
    assert 0 <= d.low < d.high <= s.range


def test_slower_plant_longer_record():
    f = facts()
    slow = ed.PlantFacts(3 * f.slowest_time_constant, f.crossover, f.dc_gain, f.poles)
    args = (1e-3, 1e4, 1e-3, "open_loop", 9.0, 24.0)
    assert ed.design(slow, *args).duration > 2.9 * ed.design(f, *args).duration


def ctx():
    return StageContext("datagen", Bench(), ControllerConfig(**PAPER_GAINS), 7)


@pytest.fixture(scope="module")
def default_record():
    """The bench-default experiment (open loop, every value derived), noise 10 N."""
    return datagen.run(datagen.Params(noise_std="10 N"), ctx())


def test_small_signal_command_keeps_the_orifice_term_below_the_leakage():
    plant = from_bench(Bench())
    p_s = 6e6
    K_q = plant.K_v * math.sqrt(p_s / 2)
    leak = plant.C_l + plant.C_tp
    a = ed.small_signal_command(K_q, leak, p_s, plant.K_a / plant.i_n)
    opening = a * plant.K_a / plant.i_n
    # at that command the metering edges' K_c is SMALL_SIGNAL_FRACTION of the null leakage
    assert K_q * opening / (2 * p_s) == pytest.approx(ed.SMALL_SIGNAL_FRACTION * leak)
    f = facts()
    c, s = ControllerConfig(**PAPER_GAINS), Bench().sensor
    args = (c.sample_time, s.range, s.gain, "open_loop", c.kp, c.output_limit)
    free = ed.design(f, *args)
    bound = ed.design(
        ed.PlantFacts(
            *(getattr(f, k) for k in ("slowest_time_constant", "crossover", "dc_gain", "poles")),
            small_signal=0.5 * free.high,
        ),
        *args,
    )
    assert bound.high == pytest.approx(0.5 * free.high)
    assert bound.rules["levels"]["limited_by"] == "small_signal"
    assert free.rules["levels"]["limited_by"] != "small_signal"


def test_bench_defaults_pass_their_checks(default_record):
    out = default_record
    r = out.results
    assert r["loop"] == "open_loop"
    assert r["record_rules"]["duration"]["source"] == "derived"
    assert r["duration"] == r["record_rules"]["duration"]["value"]
    assert r["checks_failed"] == []
    assert {c["name"] for c in r["checks"]} == {
        "record_covers_slowest_time_constant",
        "nyquist_above_crossover",
        "nyquist_above_resonance",
        "record_has_enough_samples",
    }
    assert r["excitation_band"]["high"] >= 2 * r["record_rules"]["crossover"] * 0.99
    # the levels keep the valve in its small-signal range (the linearisation's K_ce), and the
    # force still moves well above the sensor noise, inside the range
    levels = r["record_rules"]["levels"]
    assert levels["limited_by"] == "small_signal"
    assert r["excitation"]["high"] == pytest.approx(levels["small_signal"])
    y = out.datasets["y"].data
    assert 5 * 10.0 < np.std(y) < 0.5 * 1e4


def test_bench_default_record_identifies_the_static_gain(default_record):
    """Open loop, record >= 10 slowest time constants, small-signal levels: the identified
    static gain matches the simulator's linearisation (the identify stage's check passes)."""
    from hydrocli.stages.identify import stage as identify

    class Art:
        data = {k: v.data for k, v in default_record.datasets.items()}
        results = default_record.results

        def __getitem__(self, k):
            return self.data[k]

    ictx = StageContext(
        "identify", Bench(), ControllerConfig(**PAPER_GAINS), 1, inputs={"datagen": Art()}
    )
    r = identify.run(identify.Params(parameters=["omega_r", "K_q"], plain_tf=None), ictx).results
    dc = next(c for c in r["checks"] if c["name"] == "dc_gain_factor")
    assert dc["passed"], dc["message"]
    assert r["confounded"] == []


def test_short_coarse_record_fails_its_checks():
    p = datagen.Params(
        configuration="closed_loop",
        duration="10 s",
        sample_time="10 ms",
        excitation={"kind": "random_steps", "n_steps": 1002, "low": "0 N", "high": "10 kN"},
    )
    r = datagen.run(p, ctx()).results
    assert r["loop"] == "closed_loop"
    assert set(r["checks_failed"]) == {
        "record_covers_slowest_time_constant",
        "nyquist_above_crossover",
        "nyquist_above_resonance",  # the paper's 10 ms: Nyquist 314 rad/s, 1.29 x 244 rad/s
        "record_has_enough_samples",  # 1000
    }
    assert r["record_rules"]["duration"] == {
        "value": 10.0,
        "source": "manifest",
        "derived": r["record_rules"]["duration"]["derived"],
    }
    assert r["record_rules"]["duration"]["derived"] > 100


def test_a_tiny_valve_cannot_starve_the_record():
    """Issue 25, item 4: a tiny valve's loop crossover alone gave 0.198 s and 35 samples."""
    bench = Bench.model_validate({"valve": {"rated_flow": "0.3 L/min"}})
    c = StageContext(
        "datagen", bench, ControllerConfig(kp=1.0, ki=1e-4, kd=0.0, output_limit=24.0), 1
    )
    r = datagen.run(datagen.Params(), c).results
    assert r["samples"] >= 2000 and r["checks_failed"] == []
    rule = r["record_rules"]["sample_time"]["rule"]
    assert "hydraulic resonance" in rule or "samples" in rule
    assert math.pi / r["sample_time"] >= 2 * r["record_rules"]["resonance"] * (1 - 1e-9)


def test_the_resonance_check_fails_when_the_record_misses_it():
    facts = ed.PlantFacts(1.0, 100.0, 1.0, np.array([-1.0, -200 + 2290j, -200 - 2290j]))
    assert facts.resonance == pytest.approx(abs(-200 + 2290j))
    d = ed.design(facts, 1e-3, 1e4, 1e-3, "open_loop", 1.0, 10.0)
    # the controller's 1 ms cannot reach 2 x 2299 rad/s: 1 ms it is, and the check says so
    assert d.sample_time == pytest.approx(1e-3)
    p = datagen.Params(duration=d.duration, sample_time=d.sample_time)
    info = {"record_rules": {**d.rules, "crossover": 100.0}}
    out = dg_design.record_checks(p, info)
    failed = {c["name"]: c for c in out["checks"] if not c["passed"]}
    assert (
        "nyquist_above_resonance" in failed
        and "outside the data" in failed["nyquist_above_resonance"]["message"]
    )
