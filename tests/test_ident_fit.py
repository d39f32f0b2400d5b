"""fit % and the residual tests."""

import numpy as np
import pytest

from hydrocli.ident.fit import fit_percent, residual_analysis


def test_fit_percent_hand_computed():
    y = np.array([1.0, 2.0, 3.0, 4.0])
    y_hat = np.array([1.0, 2.0, 3.0, 5.0])
    # ||y - y_hat|| = 1, ||y - mean|| = sqrt(1.5^2 + 0.5^2 + 0.5^2 + 1.5^2) = sqrt(5)
    assert fit_percent(y, y_hat) == pytest.approx(100 * (1 - 1 / np.sqrt(5)))
    assert fit_percent(y, y) == 100.0
    assert fit_percent(y, np.full(4, 2.5)) == pytest.approx(0.0)
    assert fit_percent(y, -y) < 0  # unbounded below
    assert np.isnan(fit_percent(np.ones(3), np.ones(3)))
    with pytest.raises(ValueError, match="shapes"):
        fit_percent(y, y[:3])


def test_residual_analysis_white_and_independent():
    rng = np.random.default_rng(2)
    u = rng.normal(size=2000)
    e = rng.normal(size=2000)
    r = residual_analysis(e, u, 20)
    assert r["autocorr"][0] == pytest.approx(1.0)
    assert r["autocorr_bound"] == pytest.approx(2.5758 / np.sqrt(2000), rel=1e-3)
    assert r["autocorr_outside"] <= 1 and r["xcorr_outside"] <= 1


def test_residual_analysis_detects_missing_dynamics():
    rng = np.random.default_rng(3)
    u = rng.normal(size=2000)
    e = 0.5 * np.roll(u, 3) + rng.normal(size=2000)  # residual still holds u delayed 3 samples
    r = residual_analysis(e, u, 10)
    k = int(np.argmax(np.abs(r["xcorr"])))
    assert r["xlags"][k] == 3
    assert r["xcorr_outside"] >= 1
    coloured = np.convolve(rng.normal(size=2000), np.ones(5) / 5, mode="same")
    assert residual_analysis(coloured, u, 10)["autocorr_outside"] >= 3
