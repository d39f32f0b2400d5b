"""Excitation signals: levels, timing, reproducibility."""

import numpy as np
import pytest

from hydrocli import signals


def t_axis(duration=10.0, dt=0.001):
    return np.arange(int(round(duration / dt))) * dt


def test_random_steps_paper_settings():
    t = t_axis()
    x = signals.random_steps(t, 1002, 10.0, 0.0, 1e4, np.random.default_rng(3))
    assert x.min() >= 0.0 and x.max() <= 1e4
    changes = np.count_nonzero(np.diff(x)) + 1
    assert 990 <= changes <= 1002  # one level per 10/1002 s slot
    again = signals.random_steps(t, 1002, 10.0, 0.0, 1e4, np.random.default_rng(3))
    np.testing.assert_array_equal(x, again)
    other = signals.random_steps(t, 1002, 10.0, 0.0, 1e4, np.random.default_rng(4))
    assert not np.array_equal(x, other)


def test_random_steps_mean_of_uniform():
    x = signals.random_steps(t_axis(), 1002, 10.0, 0.0, 1e4, np.random.default_rng(0))
    assert abs(x.mean() - 5e3) < 400  # ~4 standard errors of the mean of 1002 levels


def test_prbs_binary_and_periodic():
    hold = 0.01
    t = np.arange(2 * 31 * 10) * 0.001  # two periods of a 5-bit sequence at 10 samples per bit
    x = signals.prbs(t, hold, -1.0, 1.0, nbits=5)
    assert set(np.unique(x)) == {-1.0, 1.0}
    np.testing.assert_array_equal(x[:310], x[310:])
    assert np.sum(x[:310] > 0) == 16 * 10  # a 5-bit m-sequence has 16 ones and 15 zeros


def test_gbn_switch_rate():
    t = np.arange(20000) * 0.01
    x = signals.gbn(t, 0.01, 0.2, 0.0, 1.0, np.random.default_rng(1))
    rate = np.count_nonzero(np.diff(x)) / (x.size - 1)
    assert abs(rate - 0.2) < 0.02
    with pytest.raises(ValueError, match="p_switch"):
        signals.gbn(t, 0.01, 0.0, 0.0, 1.0, np.random.default_rng(1))


def test_chirp_and_multisine_span_the_range():
    t = t_axis(10.0, 0.001)
    c = signals.chirp(t, 0.1, 20.0, 10.0, 2.0, 8.0)
    assert c.min() >= 2.0 - 1e-9 and c.max() <= 8.0 + 1e-9
    m = signals.multisine(t, 0.1, 20.0, 10.0, 2.0, 8.0)
    assert m.min() == pytest.approx(2.0) and m.max() == pytest.approx(8.0)
    spec = np.abs(np.fft.rfft(m - m.mean()))
    f = np.fft.rfftfreq(t.size, 0.001)
    assert spec[f > 25].max() < 1e-6 * spec.max()  # nothing outside the band
    with pytest.raises(ValueError, match="random phases need an rng"):
        signals.multisine(t, 0.1, 20.0, 10.0, 0.0, 1.0, phases="random")


def test_levels_checked():
    with pytest.raises(ValueError, match="greater than low"):
        signals.random_steps(t_axis(), 10, 10.0, 5.0, 5.0, np.random.default_rng(0))


def test_hold_mean_and_quantise():
    x = np.arange(12.0)
    np.testing.assert_allclose(signals.hold_mean(x, 3), [1, 4, 7, 10])
    q = signals.quantise(np.array([0.0, 0.004, 0.006, 12.0, -1.0]), 10, 0.0, 10.23)
    np.testing.assert_allclose(q, [0.0, 0.0, 0.01, 10.23, 0.0])
