"""ident.audit: band, empirical transfer function, confidence band, comparison."""

import numpy as np
import pytest
from scipy import signal as sps

from hydrocli.ident import audit as ia
from hydrocli.ident.estimate import Estimate
from hydrocli.ident.model import Structured
from hydrocli.manifest import Bench
from hydrocli.plant.linear import from_physical
from hydrocli.stages.physics import from_bench


def test_valid_band_edges():
    b = ia.valid_band(5.0, 0.01)
    assert b.low == pytest.approx(2 * np.pi / 5) and b.high == pytest.approx(np.pi / 0.01)
    assert b.high_reason == "Nyquist frequency"
    b = ia.valid_band(5.0, 0.001, excitation_high=300.0)
    assert b.high == 300.0 and b.high_reason == "excitation band edge"


def test_response_matches_state_space():
    num, den = np.array([2.0]), np.array([0.5, 1.0])  # 2 / (0.5 s + 1)
    A, B, C, D = sps.tf2ss(num, den)
    w = ia.frequency_grid(0.1, 100.0, 50)
    np.testing.assert_allclose(ia.ss_response(A, B, C, D, w), ia.response(num, den, w))
    assert abs(ia.response(num, den, np.array([2.0]))[0]) == pytest.approx(2 / np.sqrt(2))


def test_compare_identical_and_scaled():
    H = ia.response([1.0], [1.0, 1.0], ia.frequency_grid(0.1, 10.0))
    assert ia.compare(H, H)["max_magnitude_error_db"] == 0.0
    e = ia.compare(2 * H, H)
    assert e["max_magnitude_error_db"] == pytest.approx(20 * np.log10(2))
    assert e["max_phase_error_deg"] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("closed", [False, True])
def test_empirical_tf_recovers_a_first_order_lag(closed):
    """Open loop (H1) and closed loop (S_ry / S_ru under noisy feedback) both find G."""
    rng = np.random.default_rng(0)
    dt, n = 0.01, 2**15
    b, a = sps.cont2discrete(([5.0], [0.2, 1.0]), dt, method="zoh")[:2]
    b = np.ravel(b)
    r = rng.normal(size=n)
    noise = 0.05 * rng.normal(size=n)
    u, y = np.zeros(n), np.zeros(n)
    if closed:  # u = k (r - y_measured): the noise is fed back into u
        x = 0.0
        Ad, Bd = np.exp(-dt / 0.2), 5.0 * (1 - np.exp(-dt / 0.2))
        for k in range(n):
            y[k] = x + noise[k]
            u[k] = 0.5 * (r[k] - y[k])
            x = Ad * x + Bd * u[k]
        emp = ia.empirical_tf(u, y, dt, command=r)
    else:
        u = r
        y = sps.lfilter(b, a, u) + noise
        emp = ia.empirical_tf(u, y, dt)
    w = emp.omega
    mid = (w > 1.0) & (w < 30.0)
    truth = ia.response([5.0], [0.2, 1.0], w[mid])
    err = ia.compare(emp.H[mid], truth)
    assert err["rms_magnitude_error_db"] < 0.5
    assert np.all(emp.coherence <= 1.0 + 1e-12)


def test_confidence_band_brackets_the_model():
    nominal = from_physical(from_bench(Bench()))
    s = Structured(nominal, ("K_q", "omega_r"))
    theta = s.theta0
    cov = np.diag((0.05 * theta) ** 2)
    e = Estimate("oe_nls", s.names, theta, cov, np.c_[theta, theta], 0.0, 100, 1, 1, True, 1, "")
    w = ia.frequency_grid(0.01, 300.0, 40)
    band = ia.confidence_band(s, e, w, np.random.default_rng(1), draws=100)
    mag = ia.magnitude_db(ia.response(*s.num_den(theta), w))
    assert np.all(band["magnitude_low"] <= mag + 1e-9) and np.all(
        mag <= band["magnitude_high"] + 1e-9
    )
    assert np.max(band["magnitude_high"] - band["magnitude_low"]) > 0.1  # 5 % spread shows
    e.cov = np.full((2, 2), np.inf)
    assert ia.confidence_band(s, e, w, np.random.default_rng(1)) is None
