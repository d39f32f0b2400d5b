"""Nonlinear plant: accuracy against a tight-tolerance reference, physics checks, API."""

from __future__ import annotations

import numba
import numpy as np
import pytest
from conftest import PAPER_GAINS

from hydrocli.control import reference
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.plant import nonlinear as nl
from hydrocli.stages.physics import from_bench

PARAMS = from_bench(Bench())
CTRL = ControllerConfig(**PAPER_GAINS)


def steps(force: float, n: int, preload_samples: int = 0) -> np.ndarray:
    r = np.full(n, force)
    r[:preload_samples] = 0.0
    return r


@pytest.mark.parametrize(
    ("p_relief", "force", "tau_v", "kp"),
    [(4.246e6, 10e3, 2e-3, 9.0), (6.375e6, 5e3, 2e-3, 9.0), (5.0e6, 8e3, 0.0, 20.0)],
)
def test_force_error_below_1N_against_radau(p_relief, force, tau_v, kp):
    params = PARAMS.with_(tau_v=tau_v)
    ctrl = CTRL.model_copy(update={"kp": kp})
    ref = steps(force, 400, preload_samples=20)
    exact = reference.closed_loop(params, ctrl, ref, p_relief, method="Radau", rtol=1e-10)
    sim = nl.simulate_closed_loop(params, ctrl, ref, p_relief)
    assert np.max(np.abs(sim.force[0] - exact)) <= 1.0
    # the response really moved (not a trivially zero comparison)
    assert exact[-1] > 0.5 * force


def test_settled_state_is_an_equilibrium():
    res = nl.simulate_open_loop(PARAMS, np.zeros(300), 1e-3, p_relief=5e6)
    assert np.max(np.abs(res.force)) < 1e-6
    ps0 = nl.settled_supply_pressure(PARAMS, 5e6)
    assert np.allclose(res.p_s, ps0, rtol=1e-9)
    # pump flow balanced by its loss and the relief: pressure override above the setting
    assert ps0 > 5e6


def test_low_relief_pressure_limits_force_and_is_flagged():
    # a cracking setting whose settled supply gives A_p p_s about 8 kN
    p_relief = 3.3e6
    f_max = float(nl.max_force(PARAMS, p_relief))
    assert 7e3 < f_max < 9e3
    ref = np.stack([steps(10e3, 1500), steps(0.5 * f_max, 1500)])
    res = nl.simulate_closed_loop(PARAMS, CTRL, ref, p_relief)
    assert list(res.reachable) == [False, True]
    # the unreachable step saturates below the supply limit; the reachable one settles
    assert res.force[0, -1] < f_max + 1.0
    assert res.force[0, -1] < 10e3 - 1e3
    assert abs(res.force[1, -1] - 0.5 * f_max) < 5.0
    assert np.all(res.p1[0] <= res.p_s[0] + 1.0)


def test_batch_rows_equal_single_runs_and_threads_do_not_matter():
    pr = np.array([4.5e6, 6e6, 5.2e6])
    ref = np.stack([steps(f, 200) for f in (2e3, 9e3, 6e3)])
    batch = nl.simulate_closed_loop(PARAMS, CTRL, ref, pr)
    single = nl.simulate_closed_loop(PARAMS, CTRL, ref[1], pr[1])
    np.testing.assert_array_equal(batch.force[1], single.force[0])
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = nl.simulate_closed_loop(PARAMS, CTRL, ref, pr)
    finally:
        numba.set_num_threads(before)
    np.testing.assert_array_equal(one.force, batch.force)


def test_nonlinear_plant_stepper_matches_open_loop_batch():
    u = np.r_[np.zeros(10), np.full(40, 2.0), np.full(50, -1.0)]
    batch = nl.simulate_open_loop(PARAMS, u, 1e-3, p_relief=5.5e6)
    plant = nl.NonlinearPlant(PARAMS, p_relief=5.5e6)
    forces = []
    for uk in u:
        forces.append(plant.snapshot()["force"])
        out = plant.advance(uk, 1e-3)
    np.testing.assert_allclose(forces, batch.force[0], atol=1e-9)
    assert set(out) == {"force", "p1", "p2", "p_s", "x", "v", "x_v"}
    plant.reset()
    assert plant.snapshot()["force"] == 0.0


def test_positive_command_pushes_positive_force_and_saturates_opening():
    res = nl.simulate_open_loop(PARAMS, np.full(100, 100.0), 1e-3)
    assert res.force[0, -1] > 0
    assert np.max(res.x_v) <= 1.0 + 1e-12
    assert res.x_v[0, -1] == pytest.approx(1.0, abs=1e-3)


def test_noise_reproducible_and_seen_by_controller():
    ref = steps(3e3, 300)
    a = nl.simulate_closed_loop(PARAMS, CTRL, ref, noise_std=5.0, rng=np.random.default_rng(1))
    b = nl.simulate_closed_loop(PARAMS, CTRL, ref, noise_std=5.0, rng=np.random.default_rng(1))
    clean = nl.simulate_closed_loop(PARAMS, CTRL, ref)
    np.testing.assert_array_equal(a.force_meas, b.force_meas)
    assert np.std(a.force_meas - a.force) == pytest.approx(5.0, rel=0.2)
    assert not np.array_equal(a.force, clean.force)


def test_bad_shapes_and_steps_raise():
    with pytest.raises(ValueError):
        nl.simulate_closed_loop(PARAMS, CTRL, np.zeros((2, 3, 4)))
    with pytest.raises(ValueError):
        nl.substeps(1e-3, -1.0)
    h, n = nl.substeps(1e-3, 3e-4)
    assert n == 4 and h == pytest.approx(2.5e-4)


def test_compiled_controller_is_control_pid_exactly():
    from hydrocli.control.pid import PID

    # a 10 kN step saturates the 24 V output (kp 9 on 10 V error): anti-windup is exercised
    ctrl = CTRL.model_copy(update={"derivative_filter": 2e-3})
    ref = np.r_[np.full(150, 10e3), np.full(150, 2e3)]
    res = nl.simulate_closed_loop(PARAMS, ctrl, ref, noise_std=20.0, rng=np.random.default_rng(3))
    pid = PID.from_settings(ctrl)
    meas = res.force_meas[0]
    u = [pid.update(PARAMS.K_fF * r, PARAMS.K_fF * y) for r, y in zip(ref, meas, strict=True)]
    assert np.max(np.abs(res.u[0])) == pytest.approx(ctrl.output_limit)
    np.testing.assert_allclose(res.u[0], u, rtol=0, atol=1e-9)
