"""SVF equation-error least squares."""

import numpy as np
import pytest

from hydrocli import signals
from hydrocli.ident.model import PlainTF, Structured, simulate
from hydrocli.ident.svf import SVFLeastSquares
from hydrocli.manifest import Bench
from hydrocli.plant.linear import from_physical
from hydrocli.stages.physics import from_bench

DT = 0.001  # SVF is exact only as the sampling gets fast against the dynamics


@pytest.fixture(scope="module")
def data():
    nominal = from_physical(from_bench(Bench()))
    true = nominal.with_(K_q=0.8 * nominal.K_q, omega_r=3 * nominal.omega_r)
    t = np.arange(5000) * DT
    u = signals.random_steps(t, 100, 5.0, -0.05, 0.05, np.random.default_rng(1))
    return nominal, true, u, simulate(*true.num_den(), u, DT)


@pytest.mark.parametrize("kind", ["poisson", "butterworth"])
def test_linear_case_noise_free(data, kind):
    nominal, true, u, y = data
    s = Structured(nominal, ("K_q", "omega_r"))
    e = SVFLeastSquares(s, kind=kind, cutoff=30.0).fit(u, y, DT).estimate_
    assert "linear least squares" in e.message
    np.testing.assert_allclose(e.values, [true.K_q, true.omega_r], rtol=2e-3)


def test_single_parameter_and_inverse_gain(data):
    nominal, true, u, y = data
    one = Structured(nominal.with_(K_q=true.K_q), ("omega_r",))
    e = SVFLeastSquares(one, cutoff=30.0).fit(u, y, DT).estimate_
    assert e.values[0] == pytest.approx(true.omega_r, rel=2e-3)
    # K_ce enters through 1/K_ce: still linear; G depends on K_q/K_ce only
    kce = Structured(nominal.with_(omega_r=true.omega_r), ("K_ce",))
    e = SVFLeastSquares(kce, cutoff=30.0).fit(u, y, DT).estimate_
    assert e.values[0] == pytest.approx(nominal.K_ce / 0.8, rel=2e-3)


def test_nonlinear_parameters(data):
    nominal, _, u, _ = data
    true = nominal.with_(omega_h=0.9 * nominal.omega_h, xi_h=0.3, omega_r=1.0)
    y = simulate(*true.num_den(), u, DT)
    s = Structured(nominal.with_(omega_r=1.0), ("omega_h", "xi_h"))
    e = SVFLeastSquares(s, cutoff=300.0).fit(u, y, DT).estimate_
    assert "least_squares" in e.message and e.converged
    # omega_h dt = 0.22: the sampled-output (FOH) filtering biases the damping by ~3 %
    np.testing.assert_allclose(e.values, [true.omega_h, true.xi_h], rtol=0.05)


def test_plain_tf(data):
    _, true, u, y = data
    p = PlainTF(2, 3)
    est = SVFLeastSquares(p, cutoff=30.0).fit(u, y, DT)
    num, den = true.num_den()
    assert est.num_[-1] == pytest.approx(num[-1], rel=0.01)  # static gain
    np.testing.assert_allclose(
        np.sort(np.roots(est.den_).real), np.sort(np.roots(den).real), rtol=0.02
    )


def test_window_too_short(data):
    nominal, _, u, y = data
    s = Structured(nominal, ("K_q",))
    with pytest.raises(ValueError, match="too short"):
        SVFLeastSquares(s, cutoff=1.0).fit(u[:100], y[:100], DT)
