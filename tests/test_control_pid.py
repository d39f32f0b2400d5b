"""Discrete incremental PID (Eq. 19) and the sampled-data loop."""

import control
import numpy as np
import pytest

from hydrocli.control.closed_loop import simulate_loop, step_response
from hydrocli.control.pid import PID
from hydrocli.manifest import ControllerConfig
from hydrocli.plant.linear import LinearModel, zoh


def test_hand_computed_steps():
    pid = PID(2.0, 0.5, 1.0, 0.01)
    # e = 1, 0.5, 0.2 (r = 1): u0 = 2 + 0.5 + 1 = 3.5; u1 = 3.5 - 1 + 0.25 - 1.5 = 1.25;
    # u2 = 1.25 - 0.6 + 0.1 + 0.2 = 0.95  (Kd term: e(k) - 2 e(k-1) + e(k-2))
    assert [pid.update(1.0, y) for y in (0.0, 0.5, 0.8)] == pytest.approx([3.5, 1.25, 0.95])
    pid.reset()
    assert pid.update(1.0, 0.0) == pytest.approx(3.5)


def test_saturation_and_no_windup():
    pid = PID(1.0, 1.0, 0.0, 0.01, output_limit=2.0)
    us = [pid.update(10.0, 0.0) for _ in range(50)]
    assert max(us) == 2.0
    # error reverses: output leaves the limit at once (an integrator would have wound up)
    assert pid.update(-1.0, 0.0) < 2.0 - 1.0


def test_proportional_action_survives_saturation():
    pid = PID(2.0, 0.0, 0.0, 0.01, output_limit=1.0)
    assert [pid.update(10.0, 0.0) for _ in range(5)] == [1.0] * 5
    # positional meaning kept: u = Kp e once inside the limits (feeding back the saturated
    # u(k-1) would give 1 + 2 (0.25 - 10) -> -1 instead)
    assert pid.update(0.25, 0.0) == pytest.approx(0.5)


def test_linear_part_equals_its_transfer_function():
    pid = PID(3.0, 0.2, 0.7, 0.001, output_limit=1e9, derivative_filter=0.004)
    e = np.random.default_rng(1).normal(size=200)
    u = np.array([pid.update(ek, 0.0) for ek in e])
    _, ref = control.forced_response(pid.tf_discrete(), U=e)
    np.testing.assert_allclose(u, ref, rtol=1e-9, atol=1e-9)


def test_from_settings_and_continuous_gains():
    c = ControllerConfig(kp=9.0, ki=0.9, kd=0.2, sample_time=0.001, output_limit=24.0)
    pid = PID.from_settings(c)
    assert pid.gains == (9.0, 0.9, 0.2)
    assert pid.continuous_gains() == pytest.approx((9.0, 900.0, 2e-4))


@pytest.mark.parametrize("kw", [{"kp": -1.0}, {"ki": -0.1}, {"sample_time": 0.0}])
def test_bad_settings(kw):
    args = {"kp": 1.0, "ki": 0.1, "kd": 0.0, "sample_time": 0.01} | kw
    with pytest.raises(ValueError, match=next(iter(kw))):
        PID(**args)


PLANT = control.tf([1.0, 30.0], [0.002, 0.3, 10.0, 1.0])


class _SlowPID(PID):
    """Same controller, forces the generic (per-sample Python) loop."""


def test_fast_and_generic_loops_agree():
    rng = np.random.default_rng(0)
    r = np.ones(400)
    noise, dist = 0.01 * rng.normal(size=400), np.where(np.arange(400) > 200, 0.3, 0.0)
    a = simulate_loop(PLANT, PID(2.0, 0.05, 0.5, 0.002, 5.0, 0.003), r, 0.002, noise, dist)
    b = simulate_loop(PLANT, _SlowPID(2.0, 0.05, 0.5, 0.002, 5.0, 0.003), r, 0.002, noise, dist)
    for k in ("y", "u", "e", "gains"):
        np.testing.assert_allclose(a[k], b[k], rtol=1e-10, atol=1e-12)
    assert np.all(a["gains"] == (2.0, 0.05, 0.5))


def test_loop_equals_discrete_feedback():
    ts = 0.002
    pid = PID(2.0, 0.05, 0.5, ts, output_limit=1e9)
    out = step_response(PLANT, pid, amplitude=1.0, duration=0.5)
    # controller reads y(k) then acts, so the loop is C(z) G(z) with the strictly proper G(z)
    g = control.ss2tf(zoh(PLANT, ts))
    cl = control.feedback(pid.tf_discrete() * g, 1)
    _, ref = control.forced_response(cl, U=out["r"])
    np.testing.assert_allclose(out["y"], ref, rtol=1e-6, atol=1e-9)
    assert out["t"][1] == pytest.approx(ts)


def test_plant_change_to_same_plant_changes_nothing():
    pid = PID(2.0, 0.05, 0.5, 0.002)
    r = np.ones(300)
    a = simulate_loop(PLANT, pid, r, 0.002)
    b = simulate_loop(PLANT, pid, r, 0.002, plant_change=(0.3, PLANT))
    np.testing.assert_allclose(a["y"], b["y"], rtol=1e-8, atol=1e-10)
    c = simulate_loop(PLANT, pid, r, 0.002, plant_change=(0.3, 2.0 * PLANT))
    assert not np.allclose(a["y"][200:], c["y"][200:])


def test_linear_model_plant_and_sample_time_check():
    m = LinearModel(0.03375, 1 / 0.81, 3e-4, 3e-13, 2.155e-3, 1e-3, 79.3, 0.058, 244.0, 0.2)
    out = step_response(m, PID(9.0, 0.9, 0.2, 0.001), duration=0.3)
    ref = step_response(m.tf(), PID(9.0, 0.9, 0.2, 0.001), duration=0.3)
    np.testing.assert_array_equal(out["y"], ref["y"])
    assert np.isfinite(out["y"]).all() and out["y"].max() > 0.5
    with pytest.raises(ValueError, match="sample_time"):
        simulate_loop(m, PID(1.0, 0.1, 0.0, 0.001), np.ones(10), 0.002)


def test_pid_clamp_is_nan_safe():
    c = PID(9.0, 0.9, 0.2, 0.002)
    assert c.update(1.0, float("nan")) == 0.0
    assert c.state() == (0.0, 0.0, 0.0)  # the history is not poisoned
    assert c.update(1.0, 0.0) == pytest.approx(9.0 + 0.9 + 0.2)
