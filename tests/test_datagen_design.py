"""Datagen's experiment from the bench (issue 14 item 2, issue 13 item 1): the rules, and the
stage's derived defaults, record_rules and checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydrocli.control.pid import PID
from hydrocli.ident import design as ed
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.plant.linear import linearise
from hydrocli.stages import datagen
from hydrocli.stages.base import StageContext
from hydrocli.stages.physics import from_bench


def facts(force=0.0):
    plant = from_bench(Bench())
    return ed.plant_facts(
        linearise(plant, None, force / plant.A_p), PID.from_settings(ControllerConfig())
    )


def test_rules_follow_the_plant():
    f = facts()
    c, s = ControllerConfig(), Bench().sensor
    d = ed.design(f, c.sample_time, s.range, s.gain, "open_loop", c.kp, c.output_limit)
    assert d.duration >= ed.RECORD_FACTOR * f.slowest_time_constant
    assert d.duration < ed.RECORD_FACTOR * f.slowest_time_constant + 1
    assert math.pi / d.sample_time >= ed.NYQUIST_FACTOR * f.crossover
    assert ed.hold_band_edge(d.hold) >= ed.BAND_FACTOR * f.crossover
    assert round(d.hold / c.sample_time) * c.sample_time == pytest.approx(d.hold)
    assert d.low == -d.high and 0 < d.high <= c.output_limit


def test_closed_loop_levels_respect_the_first_sample_kick():
    c, s = ControllerConfig(), Bench().sensor
    d = ed.design(facts(), c.sample_time, s.range, s.gain, "closed_loop", 100.0, c.output_limit)
    assert (d.high - d.low) * 100.0 * s.gain <= c.output_limit + 1e-9
    assert 0 <= d.low < d.high <= s.range


def test_slower_plant_longer_record():
    f = facts()
    slow = ed.PlantFacts(3 * f.slowest_time_constant, f.crossover, f.dc_gain, f.poles)
    args = (1e-3, 1e4, 1e-3, "open_loop", 9.0, 24.0)
    assert ed.design(slow, *args).duration > 2.9 * ed.design(f, *args).duration


def ctx():
    return StageContext("datagen", Bench(), ControllerConfig(), 7)


def test_bench_defaults_pass_their_checks():
    out = datagen.run(datagen.Params(noise_std="10 N"), ctx())
    r = out.results
    assert r["loop"] == "open_loop"
    assert r["record_rules"]["duration"]["source"] == "derived"
    assert r["duration"] == r["record_rules"]["duration"]["value"]
    assert r["checks_failed"] == []
    assert {c["name"] for c in r["checks"]} == {
        "record_covers_slowest_time_constant",
        "nyquist_above_crossover",
    }
    assert r["excitation_band"]["high"] >= 2 * r["record_rules"]["crossover"] * 0.99
    # the force moves over a useful part of the sensor range, inside it
    y = out.datasets["y"].data
    assert 0.05 * 1e4 < np.std(y) < 0.5 * 1e4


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
    }
    assert r["record_rules"]["duration"] == {
        "value": 10.0,
        "source": "manifest",
        "derived": r["record_rules"]["duration"]["derived"],
    }
    assert r["record_rules"]["duration"]["derived"] > 100
