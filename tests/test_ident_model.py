"""Fast ZOH discretisation and the initial-condition conventions."""

import control
import numpy as np
import pytest

from hydrocli.ident.model import PlainTF, Structured, respond, simulate, zoh_coefficients
from hydrocli.manifest import Bench
from hydrocli.plant.linear import from_physical, simulate_zoh
from hydrocli.stages.physics import from_bench


@pytest.fixture(scope="module")
def nominal():
    return from_physical(from_bench(Bench()))


@pytest.mark.parametrize("dt", [0.01, 0.001])
def test_discretise_matches_control_c2d(nominal, dt):
    num, den = nominal.num_den()
    b, a = zoh_coefficients(num, den, dt)
    ref = control.c2d(control.tf(num, den), dt, method="zoh")
    rb, ra = np.ravel(ref.num[0][0]), np.ravel(ref.den[0][0])
    rb = np.concatenate([np.zeros(a.size - rb.size), rb]) / ra[0]
    np.testing.assert_allclose(a, ra / ra[0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(b, rb, rtol=1e-6, atol=1e-12 * np.abs(rb).max())


def test_simulate_matches_linear_simulate_zoh(nominal):
    u = np.random.default_rng(0).normal(size=600)
    y1 = simulate_zoh(nominal.tf(), u, 0.01)
    y2 = simulate(*nominal.num_den(), u, 0.01)
    np.testing.assert_allclose(y2, y1, rtol=1e-9, atol=1e-9 * np.abs(y1).max())


def test_biproper_tf():
    b, a = zoh_coefficients([2.0, 1.0], [1.0, 1.0], 0.1)  # (2s+1)/(s+1) = 2 - 1/(s+1)
    y = simulate([2.0, 1.0], [1.0, 1.0], np.ones(50), 0.1)
    assert y[0] == pytest.approx(2.0)
    assert y[-1] == pytest.approx(1.0, abs=1e-2)


def test_conventions(nominal):
    """Estimated IC reproduces a response from an unknown state; zero does not; carried = slice."""
    num, den = nominal.with_(omega_r=0.5).num_den()
    b, a = zoh_coefficients(num, den, 0.01)
    u = np.random.default_rng(1).uniform(0.0, 0.1, 400)  # leaves a large state at the window
    y_full = respond(b, a, u)
    w = slice(200, 400)
    carried = respond(b, a, u, convention="carried", start=200)
    np.testing.assert_allclose(carried, y_full[w])
    est = respond(b, a, u[w], y_full[w], "estimated")
    np.testing.assert_allclose(est, y_full[w], atol=1e-9 * np.abs(y_full).max())
    zero = respond(b, a, u[w], convention="zero")
    assert np.max(np.abs(zero - y_full[w])) > 0.1 * np.abs(y_full[w]).max()
    with pytest.raises(ValueError, match="convention"):
        respond(b, a, u, convention="guess")


def test_structured_rejects_confounded_gains(nominal):
    with pytest.raises(ValueError, match="at most one"):
        Structured(nominal, ("K_q", "K_ce"))
    with pytest.raises(ValueError, match="unknown"):
        Structured(nominal, ("Kq",))
    s = Structured(nominal, ("K_q", "omega_r"))
    m = s.model(np.array([1e-5, 0.5]))
    assert (m.K_q, m.omega_r, m.omega_h) == (1e-5, 0.5, nominal.omega_h)


def test_plain_tf_roundtrip():
    p = PlainTF(1, 2)
    theta = p.theta_of(np.array([2.0, 4.0]), np.array([1.0, 3.0, 2.0]))  # normalised by den[-1]
    num, den = p.num_den(theta)
    np.testing.assert_allclose(num, [1.0, 2.0])
    np.testing.assert_allclose(den, [0.5, 1.5, 1.0])
    assert p.names == ("b1", "b0", "a2", "a1")


def test_plain_tf_of_a_lower_order_tf_pads_with_zeros():
    """Eq. 13 without valve lag (2/3) into the default plain TF (2/4): 7 values for 7 names."""
    p = PlainTF(2, 4)
    theta = p.theta_of(np.array([1.0, 0.0, 3.0]), np.array([2.0, 1.0, 1.0, 1.0]))
    assert theta.size == len(p.names) == 7
    num, den = p.num_den(theta)
    np.testing.assert_allclose(num, [1.0, 0.0, 3.0])
    np.testing.assert_allclose(den, [0.0, 2.0, 1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="does not fit"):
        PlainTF(1, 2).theta_of(np.array([1.0]), np.array([1.0, 1.0, 1.0, 1.0]))
