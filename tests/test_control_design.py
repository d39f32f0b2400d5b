"""Optimised PID baseline, closed-loop stability and margins."""

import control
import numpy as np
import pytest

from hydrocli.control.closed_loop import step_response
from hydrocli.control.design import (
    closed_loop_matrix,
    closed_loop_stable,
    loop_margins,
    loop_tf,
    optimise_pid,
    step_cost,
)
from hydrocli.control.pid import PID, discretise_plant
from hydrocli.manifest import Bench
from hydrocli.plant.linear import from_physical
from hydrocli.stages.physics import from_bench

MODEL = from_physical(from_bench(Bench()))
TS = 1e-3


def test_closed_loop_matrix_poles_equal_feedback_poles():
    pid = PID(5.0, 0.2, 0.3, TS, derivative_filter=0.002)
    M = closed_loop_matrix(discretise_plant(MODEL, TS), pid)
    ref = control.poles(control.feedback(loop_tf(MODEL, pid), 1))
    ours = np.sort_complex(np.linalg.eigvals(M))
    ours = ours[np.abs(ours) > 1e-9]  # the extra states add poles at z = 0
    np.testing.assert_allclose(np.sort(np.abs(ours))[-len(ref) :], np.sort(np.abs(ref)), rtol=1e-6)


def test_gain_margin_marks_the_stability_boundary():
    pid = PID(9.0, 0.9, 0.2, TS)
    m = loop_margins(MODEL, pid)
    assert m["stable"] and m["gain_margin_db"] > 0 and m["phase_margin_deg"] > 0
    k = 10 ** (m["gain_margin_db"] / 20)
    for f, stable in ((0.95, True), (1.05, False)):
        scaled = PID(*(f * k * g for g in pid.gains), TS, output_limit=1e9)
        assert closed_loop_stable(MODEL, scaled) is stable
    out = step_response(
        MODEL, PID(*(1.2 * k * g for g in pid.gains), TS, output_limit=1e9), duration=0.5
    )
    assert np.abs(out["y"]).max() > 100  # unstable in simulation too


def test_optimiser_beats_paper_gains_on_its_own_cost():
    paper = PID(9.0, 0.9, 0.2, TS)
    kw = {"duration": 0.5, "overshoot_max": 5.0, "effort_max": 24.0}
    res = optimise_pid(MODEL, TS, seed=1, maxiter=8, popsize=6, x0=paper.gains, **kw)
    assert res.cost_ < step_cost(MODEL, paper, **kw)
    assert res.cost_ == pytest.approx(step_cost(MODEL, res.pid_, **kw))
    assert closed_loop_stable(MODEL, res.pid_)
    again = optimise_pid(MODEL, TS, seed=1, maxiter=8, popsize=6, x0=paper.gains, **kw)
    assert again.pid_.gains == res.pid_.gains  # seeded: reproducible


def test_cost_punishes_instability():
    assert step_cost(MODEL, PID(80.0, 0.9, 0.2, TS)) >= 1e6


def test_closed_loop_matrix_with_delay_has_the_feedback_poles():
    pid = PID(5.0, 0.2, 0.3, TS, derivative_filter=0.002, delay=1)
    M = closed_loop_matrix(discretise_plant(MODEL, TS), pid)
    ref = control.poles(control.feedback(loop_tf(MODEL, pid), 1))
    ours = np.linalg.eigvals(M)
    ours = ours[np.abs(ours) > 1e-9]
    np.testing.assert_allclose(np.sort(np.abs(ours))[-len(ref) :], np.sort(np.abs(ref)), rtol=1e-6)


@pytest.mark.parametrize("delay", [0, 1])
def test_noise_gain_is_the_simulated_output_noise(delay):
    """H2 norm from the Lyapunov equation vs the RMS of u in a long noisy simulation."""
    from hydrocli.control.closed_loop import simulate_loop
    from hydrocli.control.design import noise_gain

    pid = PID(9.0, 0.9, 0.2, TS, output_limit=1e9, derivative_filter=0.001, delay=delay)
    n = 40000
    noise = np.random.default_rng(2).normal(0.0, 0.01, n)
    u = simulate_loop(MODEL, pid, np.zeros(n), TS, noise=noise)["u"][2000:]
    assert np.std(u) / 0.01 == pytest.approx(noise_gain(MODEL, pid), rel=0.03)


def test_hf_gain_is_the_controller_gain_at_nyquist():
    from hydrocli.control.design import hf_gain

    pid = PID(9.0, 0.9, 0.2, TS, derivative_filter=0.002)
    assert hf_gain(pid) == pytest.approx(abs(complex(pid.tf_discrete()(-1.0))), rel=1e-9)


def test_noise_and_effort_limits_bind_the_optimiser():
    from hydrocli.control.design import noise_gain

    paper = PID(9.0, 0.9, 0.2, TS)
    free = optimise_pid(MODEL, TS, seed=1, maxiter=6, popsize=5, duration=0.3)
    ng = 0.5 * noise_gain(MODEL, free.pid_)
    tied = optimise_pid(
        MODEL, TS, seed=1, maxiter=6, popsize=5, duration=0.3, x0=paper.gains,
        noise_gain_max=ng, effort_max=8.0, filter_bounds=(TS, 20 * TS),
    )  # fmt: skip
    assert noise_gain(MODEL, tied.pid_) <= 1.02 * ng
    out = step_response(MODEL, tied.pid_, duration=0.3)
    assert np.abs(out["u"]).max() <= 8.0 * 1.02
    assert TS <= tied.pid_.derivative_filter <= 20 * TS
