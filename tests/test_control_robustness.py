"""Monte Carlo robustness: seeded draws, per-draw metrics, same result on every executor."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import PAPER_GAINS
from pydantic import ValidationError

from hydrocli import executors
from hydrocli.control import TRUNCATE
from hydrocli.control.bppid import BPPID, init_weights, model_jacobian
from hydrocli.control.closed_loop import simulate_loop
from hydrocli.control.metrics import step_metrics
from hydrocli.control.pid import PID, discretise_plant
from hydrocli.control.robustness import (
    METRICS,
    draw_factors,
    evaluate_batch,
    monte_carlo,
    summarise,
    verdict,
)
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.plant.linear import from_physical
from hydrocli.stages.physics import from_bench
from hydrocli.stages.tune.params import RobustnessSettings

TS = 1e-3


@pytest.fixture(scope="module")
def setup():
    lm = from_physical(from_bench(Bench()))
    pid = PID.from_settings(ControllerConfig(**PAPER_GAINS))
    bp = BPPID(
        TS,
        6,
        learning_rate=5.0,
        sensitivity=model_jacobian(discretise_plant(lm, TS), TS),
        weights=init_weights(6, np.random.default_rng(3)),
    )
    return lm, {"pid": pid, "bppid": bp}, np.ones(301)


def test_settings_are_checked():
    with pytest.raises(ValidationError, match="unknown parameter"):
        RobustnessSettings(spreads={"K_x": 0.1})
    with pytest.raises(ValidationError, match="stays positive"):
        RobustnessSettings(spreads={"K_q": 0.4})
    RobustnessSettings(spreads={"K_q": 0.4}, distribution="uniform")
    with pytest.raises(ValidationError, match=r"\[0, 1\)"):
        RobustnessSettings(spreads={"K_q": 1.0}, distribution="uniform")
    with pytest.raises(ValidationError, match="at least one"):
        RobustnessSettings(spreads={})


def test_draws_are_seeded_and_bounded():
    s = RobustnessSettings(draws=500, spreads={"K_q": 0.1, "xi_h": 0.3})
    a = draw_factors(s, np.random.default_rng(7))
    assert a.shape == (500, 2)
    assert np.array_equal(a, draw_factors(s, np.random.default_rng(7)))
    assert np.all(np.abs(a - 1) <= TRUNCATE * np.array([0.1, 0.3]) + 1e-12)
    assert 0.08 < np.std(a[:, 0]) < 0.12
    u = draw_factors(s.model_copy(update={"distribution": "uniform"}), np.random.default_rng(7))
    assert np.all(np.abs(u - 1) <= np.array([0.1, 0.3]))


def test_unit_factors_reproduce_the_nominal_loop(setup):
    lm, ctrls, r = setup
    out = evaluate_batch(lm.as_dict(), ("K_q",), {"pid": ctrls["pid"]}, r, TS, np.ones((1, 1)))
    sim = simulate_loop(lm, ctrls["pid"], r, TS)
    m = step_metrics(np.arange(r.size) * TS, sim["y"], r=r, u=sim["u"])
    assert out.shape == (1, 1, len(METRICS))
    np.testing.assert_allclose(out[0, 0, :3], [m.settling_time_2, m.overshoot, m.iae])


def test_lower_flow_gain_slows_the_pid_loop(setup):
    lm, ctrls, r = setup
    out = evaluate_batch(
        lm.as_dict(), ("K_q",), {"pid": ctrls["pid"]}, r, TS, np.array([[0.5], [1.0]])
    )
    assert out[0, 0, 2] > out[1, 0, 2]  # IAE grows as the loop gain halves


def test_same_result_serial_and_processes_and_bppid_restarts_each_draw(setup):
    lm, ctrls, r = setup
    s = RobustnessSettings(draws=6)
    runs = {}
    for kind, opts in {
        "serial": {"kind": "serial"},
        "processes": {"kind": "processes", "workers": 2, "batch_size": 2},
    }.items():
        f, v = monte_carlo(
            lm.as_dict(),
            ctrls,
            r,
            TS,
            s,
            np.random.default_rng(1),
            executors.get_executor({"executor": opts}),
        )
        runs[kind] = (f.tobytes(), v.tobytes())
        assert v.shape == (6, 2, len(METRICS))
    assert runs["serial"] == runs["processes"]
    # the first draw evaluated alone gives the same numbers: no state leaks between draws
    f = draw_factors(s, np.random.default_rng(1))
    alone = evaluate_batch(lm.as_dict(), tuple(s.spreads), ctrls, r, TS, f[3:4])
    np.testing.assert_array_equal(alone[0], np.frombuffer(runs["serial"][1]).reshape(6, 2, -1)[3])


def test_summary_counts_settled_and_ignores_nan():
    v = np.full((4, 1, len(METRICS)), np.nan)
    v[:, 0, 0] = [0.1, 0.2, np.nan, 0.3]
    v[:, 0, 1] = 5.0
    v[:, 0, 2] = 1.0
    v[:, 0, 3] = [1, 1, 0, 1]
    s = summarise(["pid"], v)["pid"]
    assert s["settled_fraction"] == 0.75
    assert s["settling_time"]["median"] == pytest.approx(0.2)
    assert s["diverged"] == 0
    assert "median 0.2 s" in verdict({"pid": s})


def test_default_and_paper_draws_are_enough_for_p5_p95():
    """1,000 draws: the empirical p95 is within about +/-1.4 percentile points (95 %)."""
    from hydrocli import manifest
    from hydrocli.stages.tune import stage as tune

    assert RobustnessSettings().draws == 1000
    half_width = 1.96 * np.sqrt(0.05 * 0.95 / 1000)
    assert half_width < 0.014
    m = manifest.load("paper")
    params = tune.Params.model_validate(m.stages["tune"].model_dump(exclude={"reads", "writes"}))
    assert params.robustness is not None and params.robustness.draws >= 1000


def test_covariance_draws_have_the_covariance():
    from hydrocli.control.robustness import draw_covariance

    values = np.array([2.0, 50.0])
    cov = np.array([[0.04, 0.3], [0.3, 6.25]])  # sd 0.2 and 2.5, correlation 0.6
    f = draw_covariance(values, cov, 20000, np.random.default_rng(3))
    x = f * values
    np.testing.assert_allclose(np.cov(x.T), cov, rtol=0.05)
    assert np.all(x > 0)
    wide = draw_covariance(values, cov, 2000, np.random.default_rng(3), scale=2.0)
    assert np.std(wide[:, 0] * 2.0) == pytest.approx(0.4, rel=0.08)
    with pytest.raises(ValueError, match="not finite"):
        draw_covariance(values, np.full((2, 2), np.inf), 5, np.random.default_rng(0))


def test_margins_per_draw_match_the_exact_margins(setup):
    from hydrocli.control.design import loop_margins

    lm, ctrls, r = setup
    rows = np.array([[0.8], [1.0], [1.25]])
    out = evaluate_batch(lm.as_dict(), ("K_q",), ctrls, r, TS, rows)
    keys = list(METRICS)
    names = list(ctrls)
    for i, f in enumerate(rows[:, 0]):
        exact = loop_margins(lm.with_(K_q=lm.K_q * f), ctrls["pid"])
        j = names.index("pid")
        assert out[i, j, keys.index("gain_margin")] == pytest.approx(
            exact["gain_margin_db"], abs=0.02
        )
        assert out[i, j, keys.index("phase_margin")] == pytest.approx(
            exact["phase_margin_deg"], abs=0.05
        )
    if "bppid" in names:  # time-varying gains: no margins
        assert np.all(np.isnan(out[:, names.index("bppid"), keys.index("gain_margin")]))


def test_batched_grid_margins_are_the_single_plant_numbers(setup):
    """One stacked solve for all draws gives exactly (bit for bit) each draw's own margins,
    an unstable draw included (NaN)."""
    from hydrocli.control.design import (
        margins_on_grid,
        margins_on_grid_batch,
        margins_on_grid_many,
    )

    lm, ctrls, _ = setup
    factors = [0.5, 0.8, 1.0, 1.25, 2.0, 40.0]  # the last one destabilises the loop
    plants = [discretise_plant(lm.with_(K_q=lm.K_q * f), TS) for f in factors]
    batch = margins_on_grid_batch(plants, ctrls["pid"])
    single = [margins_on_grid(p, ctrls["pid"]) for p in plants]
    assert np.isnan(batch[-1]).all() and np.isfinite(batch[2]).all()
    np.testing.assert_array_equal(np.array(batch), np.array(single))
    assert margins_on_grid_batch([], ctrls["pid"]) == []
    # two controllers share the plants' responses: still each one's own numbers
    other = PID(0.3, 40.0, 0.0, TS)
    both = margins_on_grid_many(plants, [ctrls["pid"], other])
    assert np.isfinite(np.array(both[1])).any() and np.isnan(np.array(both[1])).any()
    np.testing.assert_array_equal(np.array(both[0]), np.array(single))
    np.testing.assert_array_equal(
        np.array(both[1]), np.array([margins_on_grid(p, other) for p in plants])
    )
