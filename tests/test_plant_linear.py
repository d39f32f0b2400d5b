"""Linear model (Eq. 1-12) against the numerical linearisation of the nonlinear simulator."""

from __future__ import annotations

import control
import numpy as np
import pytest
from conftest import PAPER_GAINS

from hydrocli.control.pid import PID
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.plant import linear
from hydrocli.plant import nonlinear as nl
from hydrocli.stages.physics import from_bench

PARAMS = from_bench(Bench())


def hydraulic_pair(poles: np.ndarray) -> complex:
    pair = poles[poles.imag > 1.0]
    assert pair.size == 1
    return complex(pair[0])


def slowest_real(poles: np.ndarray, near: float) -> float:
    real = poles[np.abs(poles.imag) < 1e-9].real
    return float(real[np.argmin(np.abs(real + near))])


@pytest.mark.parametrize(("p_s", "p_L"), [(4.5e6, 0.0), (6e6, 0.0), (6e6, 2e6), (5e6, -3e6)])
@pytest.mark.parametrize("tau_v", [0.0, 2e-3])
def test_numerical_linearisation_matches_physical_poles(p_s, p_L, tau_v):
    params = PARAMS.with_(tau_v=tau_v)
    model = linear.from_physical(params, p_s, p_L)
    sys = linear.linearise(params, p_s, p_L)
    poles = np.linalg.eigvals(sys.A)
    pair = hydraulic_pair(poles)
    assert abs(pair) == pytest.approx(model.omega_h, rel=0.02)
    assert -pair.real / abs(pair) == pytest.approx(model.xi_h, rel=0.03)
    # omega_r: the leakage pole of Eq. 8 (the other slow real pole is the common-mode one)
    assert -slowest_real(poles, model.omega_r) == pytest.approx(model.omega_r, rel=0.03)
    if tau_v > 0:
        assert np.min(np.abs(poles + 1.0 / tau_v)) < 1e-6 / tau_v
    # same DC gain from amplifier volts to sensor volts (K_a K_sv K_q/K_ce A_p K_fF)
    assert control.dcgain(sys) == pytest.approx(model.gain, rel=0.02)


def test_physical_values_are_those_of_the_parameter_set():
    model = linear.from_physical(PARAMS, 6e6)
    # the parameter set was chosen for omega_h ~ 244 rad/s, xi_h ~ 0.2 (sanity, not a target)
    assert 200 < model.omega_h < 290 and 0.1 < model.xi_h < 0.3
    assert model.K_q == pytest.approx(PARAMS.K_v * np.sqrt(3e6))


def test_operating_point_holds_the_load_pressure():
    state, cmd, par = linear.operating_point(PARAMS, 6e6, 2e6)
    assert state[1] - state[2] == pytest.approx(2e6, rel=1e-9)
    assert state[3] == pytest.approx(PARAMS.A_p * 2e6 / PARAMS.K, rel=1e-6)  # spring balance
    assert cmd > 0  # the valve opens a little to make up for the leakage
    out = np.empty(6)
    nl.rhs(state, cmd, par, out)
    assert np.max(np.abs(out[1:])) < 1e-3


def _linear_closed_loop(model: linear.LinearModel, tau_v: float, ctrl: ControllerConfig, ref_v):
    g = model.tf()
    if tau_v > 0:
        g = g * control.tf([1.0], [tau_v, 1.0])
    d = linear.zoh(g, ctrl.sample_time)
    A, B, C = (np.asarray(m, dtype=float) for m in (d.A, d.B, d.C))
    x = np.zeros(A.shape[0])
    pid = PID.from_settings(ctrl)
    y = np.empty(ref_v.size)
    for k, r in enumerate(ref_v):
        y[k] = (C @ x)[0]
        u = pid.update(r, y[k])
        x = A @ x + B[:, 0] * u
    return y


def test_small_closed_loop_steps_agree():
    ctrl = ControllerConfig(**PAPER_GAINS)
    force = 100.0  # p_L = 46 kPa: small against p_s
    ref = np.full(800, force)
    sim = nl.simulate_closed_loop(PARAMS, ctrl, ref, nl.cracking_for_supply(PARAMS, 6e6))
    model = linear.from_physical(PARAMS, 6e6, 0.0)
    y_lin = _linear_closed_loop(model, PARAMS.tau_v, ctrl, ref * PARAMS.K_fF) / PARAMS.K_fF
    assert np.max(np.abs(sim.force[0] - y_lin)) < 0.01 * force  # measured ~0.3 %
    assert sim.force[0, -1] == pytest.approx(force, rel=0.02)  # it did respond


def test_default_supply_is_where_the_simulator_settles():
    model = linear.from_physical(PARAMS)
    p_s = float(nl.settled_supply_pressure(PARAMS))
    assert p_s > PARAMS.p_relief  # the relief's override at the pump flow
    assert model.K_q == pytest.approx(PARAMS.K_v * np.sqrt(p_s / 2.0))
