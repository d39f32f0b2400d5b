"""BP-PID credit: learning measured against a fixed PID at the network's initial gains."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import PAPER_GAINS

from hydrocli.control.bppid import BPPID
from hydrocli.control.closed_loop import simulate_loop
from hydrocli.control.pid import PID
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.plant.linear import from_physical
from hydrocli.stages.base import StageContext
from hydrocli.stages.physics import from_bench
from hydrocli.stages.tune import stage as tune

SMALL = {
    "model": "nominal",
    "duration": 0.3,
    "controllers": ["pid", "bppid"],
    "bppid": {"credit_seeds": 4},
    "scenarios": [
        {"name": "unit_step"},
        {"name": "plant_change", "change_at": 0.15, "change_gain": 0.5, "after": 2.0},
    ],
}


def _ctx():
    return StageContext("tune", Bench(), ControllerConfig(**PAPER_GAINS), 7, inputs={})


@pytest.fixture(scope="module")
def out():
    return tune.run(tune.Params.model_validate(SMALL), _ctx())


def test_three_references_per_seed(out):
    c = out.results["bppid_credit"]
    assert c["seeds"] == 4 and c["scenario"] == "unit_step"
    assert set(c["variants"]) == {"learning", "frozen", "initial_gains"}
    for v in c["variants"].values():
        assert v["overshoot"]["n"] == 4
    gains = out.datasets["credit/network_gains"].data
    assert gains.shape == (4, 3) and len({tuple(g) for g in gains}) == 4  # distinct networks
    # seed 0 is the tuned network: the same response as the stage's own bppid run
    np.testing.assert_array_equal(
        out.datasets["credit/seed0/learning/y"].data, out.datasets["unit_step/bppid/y"].data
    )
    assert c["seed0"]["learning"]["overshoot"] == pytest.approx(
        out.results["metrics"]["unit_step"]["bppid"]["step"]["overshoot"]
    )
    assert c["pid"]["overshoot"] == out.results["metrics"]["unit_step"]["pid"]["step"]["overshoot"]


def test_initial_gains_reference_is_a_fixed_pid_at_the_networks_first_gains(out):
    """Recomputed by hand: a PID at gains[0] through the readable reference loop."""
    g = out.datasets["credit/network_gains"].data[0]
    assert list(g) == out.results["controllers"]["bppid"]["initial_gains"]
    plant = from_physical(from_bench(Bench()), valve_lag=True).tf()  # the nominal model
    pid = PID(*g, 1e-3, 24.0)
    r = np.ones(301)
    ref = simulate_loop(plant, pid, r, 1e-3, compiled=False)
    np.testing.assert_allclose(
        out.datasets["credit/seed0/initial_gains/y"].data, ref["y"], rtol=1e-9, atol=1e-12
    )


def test_learning_effect_is_the_paired_difference(out):
    d = out.datasets
    eff = out.results["bppid_credit"]["learning_effect"]["vs_initial_gains"]
    diff = d["credit/learning/overshoot"].data - d["credit/initial_gains/overshoot"].data
    assert eff["overshoot_points"]["mean"] == pytest.approx(diff.mean())
    assert eff["overshoot_points"]["std"] == pytest.approx(diff.std(ddof=1))
    iae = d["credit/learning/iae_per_scenario"].data / d["credit/frozen/iae_per_scenario"].data
    fro = out.results["bppid_credit"]["learning_effect"]["vs_frozen"]
    assert fro["iae_percent_per_scenario"]["plant_change"]["mean"] == pytest.approx(
        100 * (iae[:, 1] - 1).mean()
    )


def test_headline_says_where_the_advantage_comes_from(out):
    h = out.results["headline"]
    assert "fixed PID at the network's initial gains" in h and "4 seeded networks" in h
    assert "frozen network" in h and "manifest PID" in h


def test_without_learning_the_effect_vs_frozen_is_zero():
    p = tune.Params.model_validate(
        {**SMALL, "bppid": {"credit_seeds": 2, "learning": False}, "controllers": ["bppid"]}
    )
    c = tune.run(p, _ctx()).results["bppid_credit"]
    assert c["learning_effect"]["vs_frozen"]["iae_percent"]["mean"] == 0.0
    assert c["pid"] is None and "manifest PID" not in c["headline"]


def test_frozen_network_is_not_a_fixed_pid():
    """The frozen network's gains follow its inputs, so it is a distinct reference."""
    plant = from_physical(from_bench(Bench())).tf()
    net = BPPID(1e-3, rng=np.random.default_rng(3), learning=False, signal_scale=10.0)
    sim = simulate_loop(plant, net, np.ones(200), 1e-3)
    assert np.ptp(sim["gains"][:, 0]) > 0.0
