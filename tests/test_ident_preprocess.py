"""Select range, offsets, filtering, decimation."""

import numpy as np
import pytest

from hydrocli.ident.preprocess import prepare


def record(n=1000, dt=0.01):
    t = np.arange(n) * dt
    u = 1.0 + np.sin(t)
    y = 5.0 + np.cos(t)
    return t, u, y


def test_windows_paper_split():
    t, u, y = record()
    p = prepare(t, u, y, (0.0, 5.0), (5.0, None))
    assert (p.estimation.start, p.estimation.stop) == (0, 500)
    assert (p.validation.start, p.validation.stop) == (500, 1000)
    assert p.record["estimation"] == {"start_s": 0.0, "stop_s": 5.0, "samples": 500}
    assert p.record["offset"] == {"method": "none", "u": 0.0, "y": 0.0}


def test_offsets_one_operating_point_for_both_windows():
    t, u, y = record()
    p = prepare(t, u, y, (0.0, 5.0), (5.0, 10.0), offset="mean")
    assert p.u[p.estimation].mean() == pytest.approx(0.0, abs=1e-12)
    assert p.record["offset"]["y"] == pytest.approx(y[:500].mean())
    np.testing.assert_allclose(p.y + p.record["offset"]["y"], y)  # same offset everywhere
    q = prepare(t, u, y, (0.0, 5.0), (5.0, 10.0), offset="initial")
    assert q.u[0] == 0.0 and q.y[0] == 0.0


def test_decimation_keeps_the_input_integral():
    t, u, y = record()
    p = prepare(t, u, y, (0.0, 5.0), (5.0, None), decimate=5)
    assert p.dt == pytest.approx(0.05)
    assert p.u.sum() * p.dt == pytest.approx(u.sum() * 0.01)
    np.testing.assert_allclose(p.y, y[::5])
    assert p.record["sample_time"] == pytest.approx(0.05)


def test_lowpass_recorded_and_checked():
    t, u, y = record()
    noisy = y + 0.1 * np.random.default_rng(0).normal(size=y.size)
    p = prepare(t, u, noisy, (0.0, 5.0), (5.0, None), lowpass=20.0)
    assert np.std(p.y - y) < 0.5 * np.std(noisy - y)
    assert p.record["lowpass"]["corner_rad_s"] == 20.0
    with pytest.raises(ValueError, match="Nyquist"):
        prepare(t, u, y, (0.0, 5.0), (5.0, None), lowpass=1000.0)


def test_empty_window_is_an_error():
    t, u, y = record()
    with pytest.raises(ValueError, match="validation window"):
        prepare(t, u, y, (0.0, 5.0), (20.0, 30.0))
    with pytest.raises(ValueError, match="offset"):
        prepare(t, u, y, (0.0, 5.0), (5.0, None), offset="linear")
