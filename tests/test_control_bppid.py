"""BP-PID: gradient vs finite differences, update rule, learning helps, persistence."""

import json

import control
import numpy as np
import pytest

from hydrocli.control.bppid import (
    BPPID,
    backward,
    forward,
    hidden_size,
    init_weights,
    model_jacobian,
    online_gradient,
)
from hydrocli.control.closed_loop import simulate_loop

SPAN = np.array([5.0, 0.5, 1.0])


def _loss(w, p, du_dK, e0, J, K0):
    """E = e(k+1)^2 / 2 with y(k+1) linear in u(k): e(k+1) = e0 - J (u(W) - u(W0))."""
    o, _ = forward(w, p)
    return 0.5 * (e0 - J * float((SPAN * o - K0) @ du_dK)) ** 2


def test_online_gradient_matches_finite_differences():
    rng = np.random.default_rng(7)
    w = init_weights(6, rng, scale=1.0)
    p = rng.normal(size=4)
    du_dK, e0, J = rng.normal(size=3), 0.7, -1.3
    o, cache = forward(w, p)
    g = online_gradient(w, cache, SPAN, du_dK, e0, J)
    K0 = SPAN * o
    h = 1e-6
    for name, arr in w.items():
        num = np.zeros_like(arr)
        for idx in np.ndindex(arr.shape):
            plus = {k: v.copy() for k, v in w.items()}
            minus = {k: v.copy() for k, v in w.items()}
            plus[name][idx] += h
            minus[name][idx] -= h
            lp, lm = _loss(plus, p, du_dK, e0, J, K0), _loss(minus, p, du_dK, e0, J, K0)
            num[idx] = (lp - lm) / (2 * h)
        np.testing.assert_allclose(g[name], num, rtol=1e-5, atol=1e-9, err_msg=name)


def test_backward_matches_finite_differences_of_outputs():
    rng = np.random.default_rng(2)
    w = init_weights(4, rng, scale=2.0)  # large weights: saturating units expose slips
    p, c = rng.normal(size=4), rng.normal(size=3)
    _, cache = forward(w, p)
    g = backward(w, cache, c)
    h = 1e-6
    W1 = w["W1"]
    for idx in np.ndindex(W1.shape):
        wp = {k: v.copy() for k, v in w.items()}
        wp["W1"][idx] += h
        assert g["W1"][idx] == pytest.approx(
            (forward(wp, p)[0] - forward(w, p)[0]) @ c / h, rel=1e-4, abs=1e-8
        )


def test_update_rule_applies_momentum_once():
    rng = np.random.default_rng(0)
    c = BPPID(
        0.01,
        hidden=5,
        learning_rate=0.3,
        momentum=0.5,
        sensitivity=1.0,
        rng=rng,
        kp_range=(0, 5),
        ki_range=(0, 0.5),
        kd_range=(0, 1),
    )
    w0 = {k: v.copy() for k, v in c.weights.items()}
    c.update(1.0, 0.0)
    _, cache1 = forward(w0, c._cache[0])
    du1 = c._du_dK.copy()
    c.update(1.0, 0.2)  # first learning step: dW1 = -eta g1
    g1 = online_gradient(w0, cache1, c.span, du1, 0.8, 1.0)
    w1 = {k: w0[k] - 0.3 * g1[k] for k in w0}
    for k in w0:
        np.testing.assert_allclose(c.weights[k], w1[k], rtol=1e-12, atol=1e-15)
    _, cache2 = forward(w1, c._cache[0])
    du2 = c._du_dK.copy()
    c.update(1.0, 0.5)  # dW2 = -eta g2 + alpha dW1 (once)
    g2 = online_gradient(w1, cache2, c.span, du2, 0.5, 1.0)
    for k in w0:
        np.testing.assert_allclose(
            c.weights[k], w1[k] - 0.3 * g2[k] + 0.5 * (w1[k] - w0[k]), rtol=1e-12, atol=1e-15
        )


def test_learning_improves_on_initial_gains():
    plant = control.tf([2.0], [0.05, 1.0, 0.0])  # integrating plant, initial gains far too low
    ts, n = 0.01, 3000
    r = np.where((np.arange(n) // 300) % 2 == 0, 1.0, -1.0)
    iae = {}
    for lr in (0.0, 0.3):
        w = init_weights(12, np.random.default_rng(3))
        w["b2"] = np.full(3, -3.0)  # logistic outputs ~0.05 of the range
        c = BPPID(
            ts,
            kp_range=(0, 5),
            ki_range=(0, 0.05),
            kd_range=(0, 1),
            learning_rate=lr,
            weights=w,
            sensitivity=1.0,
        )
        out = simulate_loop(plant, c, r, ts)
        iae[lr] = np.abs(out["e"][-600:]).sum() * ts
        if lr:
            assert out["gains"][-1, 0] > 3 * out["gains"][0, 0]
    assert iae[0.3] < 0.5 * iae[0.0]


def test_model_jacobian_is_first_markov_parameter():
    plant = control.tf([6.0], [1.0, 3.0])  # 2 * 3 / (s + 3)
    assert model_jacobian(plant, 0.1) == pytest.approx(2.0 * (1.0 - np.exp(-0.3)), rel=1e-9)


def test_frozen_network_keeps_its_weights():
    c = BPPID(0.001, learning=False, rng=np.random.default_rng(1))
    for y in np.linspace(0, 1, 50):
        c.update(1.0, y)
    w = init_weights(12, np.random.default_rng(1))
    np.testing.assert_array_equal(c.weights["W1"], w["W1"])
    assert all(0 <= g for g in c.gains)


def test_state_round_trip_and_reset_keeps_weights():
    c = BPPID(0.001, hidden=7, learning_rate=0.1, rng=np.random.default_rng(5), sensitivity=0.05)
    for y in (0.0, 0.1, 0.3, 0.6):
        c.update(1.0, y)
    d = BPPID.from_state(c.state_dict())
    json.dumps(c.state_dict())
    for k in c.weights:
        np.testing.assert_array_equal(c.weights[k], d.weights[k])
    c.reset()
    d.reset()
    assert [c.update(1.0, y) for y in (0.0, 0.2)] == [d.update(1.0, y) for y in (0.0, 0.2)]


def test_hidden_size_and_bad_settings():
    assert hidden_size() == 12
    with pytest.raises(ValueError, match="hidden"):
        BPPID(0.001, hidden=0)
    with pytest.raises(ValueError, match="kp_range"):
        BPPID(0.001, kp_range=(-1.0, 2.0))
    with pytest.raises(ValueError, match="sample_time"):
        BPPID(0.0)


def test_nan_input_gives_zero_and_leaves_the_weights():
    c = BPPID(0.002, rng=np.random.default_rng(0))
    c.update(1.0, 0.0)
    before = {k: v.copy() for k, v in c.weights.items()}
    assert c.update(1.0, float("nan")) == 0.0
    assert all(np.array_equal(before[k], c.weights[k]) for k in before)
    c.update(1.0, 0.1)
    assert all(np.isfinite(v).all() for v in c.weights.values())
