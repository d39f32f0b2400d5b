"""Step metrics: agreement with control.step_info, preload, direction, non-settling."""

import math

import control
import numpy as np
import pytest

from hydrocli.control.metrics import step_metrics

SYSTEMS = [
    control.tf([1.0], [1.0, 1.0]),  # first order
    control.tf([4.0], [1.0, 0.8, 4.0]),  # underdamped second order
    control.tf([2.0], [0.1, 1.0, 1.0]),  # overdamped, gain 2
    control.tf([-0.5, 10.0], [0.05, 1.2, 3.0, 10.0]),  # third order, zero
]


def _info(t, y, yf):
    return control.step_info(y, T=t, yfinal=yf)


@pytest.mark.parametrize("sys", SYSTEMS)
def test_agrees_with_step_info_from_zero(sys):
    t = np.linspace(0.0, 30.0, 3001)
    _, y = control.step_response(sys, t)
    yf = float(control.dcgain(sys))
    ref = _info(t, y, yf)
    m = step_metrics(t, y, yf=yf)
    assert m.settled
    assert m.rise_time == pytest.approx(ref["RiseTime"], abs=1e-12)
    assert m.settling_time_2 == pytest.approx(ref["SettlingTime"], abs=1e-12)
    assert m.overshoot == pytest.approx(ref["Overshoot"], rel=1e-9, abs=1e-9)
    assert m.peak == pytest.approx(ref["Peak"], rel=1e-12)
    assert m.peak_time == pytest.approx(ref["PeakTime"], abs=1e-12)
    five = control.step_info(y, T=t, yfinal=yf, SettlingTimeThreshold=0.05)
    assert m.settling_time_5 == pytest.approx(five["SettlingTime"], abs=1e-12)


@pytest.mark.parametrize("sys", SYSTEMS[1:3])
@pytest.mark.parametrize("amp", [2.5, -1.5])
def test_step_from_preload_matches_shifted_step_info(sys, amp):
    t = np.linspace(0.0, 30.0, 3001)
    _, ys = control.step_response(sys, t)
    pre, t_step = 3.0, 1.0
    tt = np.concatenate([np.linspace(0.0, t_step, 101)[:-1], t + t_step])
    yy = np.concatenate([np.full(100, pre), pre + amp * ys])
    yf = pre + amp * float(control.dcgain(sys))
    m = step_metrics(tt, yy, yf=yf, t_step=t_step)
    ref = _info(t, amp * ys, amp * float(control.dcgain(sys)))
    assert m.y0 == pre
    assert m.rise_time == pytest.approx(ref["RiseTime"], abs=1e-9)
    assert m.settling_time_2 == pytest.approx(ref["SettlingTime"], abs=1e-9)
    assert m.overshoot == pytest.approx(ref["Overshoot"], rel=1e-9, abs=1e-9)
    assert m.peak == pytest.approx(pre + math.copysign(ref["Peak"], amp), rel=1e-12)
    assert m.peak_time == pytest.approx(ref["PeakTime"], abs=1e-9)


def test_never_settling_response_is_not_settled():
    t = np.linspace(0.0, 20.0, 2001)
    y = 1.0 - np.cos(2.0 * t)  # undamped oscillation about 1
    m = step_metrics(t, y, r=1.0)
    assert not m.settled
    assert math.isnan(m.settling_time_2) and math.isnan(m.settling_time_5)
    assert m.overshoot == pytest.approx(100.0, rel=1e-3)
    d = m.as_dict()
    assert d["settled"] is False and math.isnan(d["settling_time_2"])


def test_response_that_never_reaches_the_reference():
    t = np.linspace(0.0, 5.0, 501)
    y = 0.5 * (1.0 - np.exp(-3.0 * t))  # settles at half the reference
    m = step_metrics(t, y, r=1.0)
    assert not m.settled and math.isnan(m.rise_time)
    assert m.steady_state_error == pytest.approx(0.5, rel=1e-3)
    assert m.iae > 2.0


def test_entering_band_only_at_the_end_is_not_settled():
    t = np.linspace(0.0, 1.0, 1001)
    y = np.minimum(t / 0.99, 1.0)  # reaches 1 at 0.99 s, 1 % of the record before the end
    assert not step_metrics(t, y, r=1.0).settled
    assert step_metrics(t, np.minimum(t / 0.5, 1.0), r=1.0).settled


def test_integral_and_effort_metrics():
    t = np.linspace(0.0, 2.0, 2001)
    y = 1.0 - np.exp(-5.0 * t)
    u = 2.0 * np.exp(-5.0 * t)
    m = step_metrics(t, y, r=np.ones_like(t), u=u)
    assert m.iae == pytest.approx(0.2, rel=1e-3)  # int e^-5t = 1/5
    assert m.itae == pytest.approx(0.04, rel=1e-3)  # int t e^-5t = 1/25
    assert m.control_effort == pytest.approx(0.4, rel=1e-3)
    assert m.control_peak == 2.0
    assert m.steady_state_error == pytest.approx(0.0, abs=1e-4)


def test_bad_inputs():
    with pytest.raises(ValueError):
        step_metrics([0.0, 1.0], [0.0])
    flat = step_metrics(np.arange(10.0), np.ones(10))
    assert not flat.settled and math.isnan(flat.overshoot)


# ---------------------------------------- where control.step_info is not used, and why
def test_step_info_calls_a_response_entering_the_band_at_its_last_sample_settled():
    """The 5 % tail rule: step_info gives a settling time; ours says it did not settle."""
    t = np.linspace(0.0, 1.0, 1001)
    y = np.minimum(t / 0.999, 1.0)
    info = control.step_info(y, T=t, yfinal=1.0)
    assert info["SettlingTime"] == pytest.approx(0.98, abs=2e-3)  # a number that looks fine
    m = step_metrics(t, y, r=1.0)
    assert math.isnan(m.settling_time_2) and not m.settled


def test_step_info_raises_where_the_response_never_reaches_90_percent():
    t = np.linspace(0.0, 5.0, 501)
    y = 0.5 * (1.0 - np.exp(-3.0 * t))
    with pytest.raises(IndexError):
        control.step_info(y, T=t, yfinal=1.0)
    m = step_metrics(t, y, yf=1.0)
    assert math.isnan(m.rise_time) and math.isnan(m.settling_time_5)


def test_overshoot_is_ours_because_step_info_rounds_it_differently():
    """step_info's 100 (max - yf) / yf and our (max z - 1) 100 agree to 1e-13 but not in the
    last bits, and the artefacts store the bits: keeping ours keeps them."""
    t = np.linspace(0.0, 30.0, 3001)
    _, y = control.step_response(SYSTEMS[1], t)
    yf = float(control.dcgain(SYSTEMS[1]))
    ours = step_metrics(t, y, yf=yf).overshoot
    theirs = control.step_info(y, T=t, yfinal=yf)["Overshoot"]
    assert ours == pytest.approx(theirs, rel=1e-13)
    a, b = 1.3, 0.7  # a response peaking at 1.3 b (from a preload of 2) towards b
    y = np.array([2.0, 2.0 + a * b, 2.0 + b, 2.0 + b])
    ours = step_metrics(np.arange(4.0), y, yf=2.0 + b).overshoot
    theirs = control.step_info(y - 2.0, T=np.arange(4.0), yfinal=b)["Overshoot"]
    assert ours == pytest.approx(theirs, rel=1e-13) and ours != theirs


def test_peak_is_the_output_with_its_preload_step_info_gives_the_excursion():
    t = np.linspace(0.0, 30.0, 3001)
    _, ys = control.step_response(SYSTEMS[1], t)
    y = 3.0 + ys  # a force loop from a preload of 3
    m = step_metrics(t, y, yf=3.0 + float(control.dcgain(SYSTEMS[1])))
    assert m.peak == pytest.approx(3.0 + control.step_info(ys, T=t)["Peak"], rel=1e-12)
