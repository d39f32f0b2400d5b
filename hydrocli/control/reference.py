"""Reference integrations of the nonlinear plant with general-purpose ODE solvers.

Same model (the compiled :func:`hydrocli.plant.nonlinear.rhs`) and the same sampled
controller as :func:`hydrocli.plant.nonlinear.simulate_closed_loop`, but each sample interval is
integrated by ``scipy.integrate.solve_ivp`` (restarted at every sample, because the held command
jumps there).  It lives in control/, not plant/, because it closes the loop with the
:class:`~hydrocli.control.pid.PID` itself.  Used by the accuracy tests and
``benchmarks/plant_speed.py``; far too slow for the stages.
"""

from __future__ import annotations

import control
import numpy as np
from scipy.integrate import solve_ivp

from hydrocli.control.pid import PID
from hydrocli.plant import nonlinear as nl
from hydrocli.plant.params import PIDSettings, PlantParams

__all__ = ["plant_rhs", "closed_loop", "state_scale", "closed_loop_nlsys"]


def plant_rhs(par: np.ndarray):
    """``f(t, y, cmd) -> dy/dt`` for general solvers, the state ``[x_v, p1, p2, x, v, p_s]``
    (SI), wrapping the compiled right-hand side."""

    def f(t, y, cmd):
        out = np.empty(6)
        nl.rhs(np.asarray(y, dtype=float), cmd, par, out)
        return out

    return f


def _sampled_loop(params, controller, force_ref, p_relief, integrate) -> np.ndarray:
    """The loop's PID closing the loop once per sample; ``integrate(f, s, cmd, ts)``
    advances the plant state ``s`` over one sample with the command held."""
    par = nl.pack(params, p_relief, 1)[0]
    s = nl.initial_state(params, p_relief, 1)[0]
    f = plant_rhs(par)
    ts = float(controller.sample_time)
    pid = PID.from_settings(controller)
    force_ref = np.asarray(force_ref, dtype=float)
    out = np.empty(force_ref.size)
    for k, r in enumerate(force_ref):
        out[k] = params.A_p * (s[1] - s[2])
        u = pid.update(params.K_fF * r, params.K_fF * out[k])
        cmd = float(nl.opening_command(u, par))
        s = integrate(f, s, cmd, ts)
        if params.tau_v <= 0:
            s[0] = cmd
    return out


def closed_loop(
    params: PlantParams,
    controller: PIDSettings,
    force_ref: np.ndarray,
    p_relief: float | None = None,
    method: str = "LSODA",
    rtol: float = 1e-9,
    atol: float | np.ndarray | None = None,
) -> np.ndarray:
    """Force [N] of one scenario, every sample, integrated by ``solve_ivp``.

    ``atol`` defaults to a per-state scale (1e-9 opening, 1e-3 Pa, 1e-12 m, 1e-10 m/s).
    """
    atol = np.array([1e-9, 1e-3, 1e-3, 1e-12, 1e-10, 1e-3]) if atol is None else atol

    def integrate(f, s, cmd, ts):
        sol = solve_ivp(f, (0.0, ts), s, method=method, rtol=rtol, atol=atol, args=(cmd,))
        return sol.y[:, -1].copy()

    return _sampled_loop(params, controller, force_ref, p_relief, integrate)


def state_scale() -> np.ndarray:
    """Typical magnitudes of ``[x_v, p1, p2, x, v, p_s]`` (SI), for absolute tolerances."""
    return np.array([1.0, 1e6, 1e6, 1e-2, 1e-1, 1e6])


def closed_loop_nlsys(
    params: PlantParams,
    controller: PIDSettings,
    force_ref: np.ndarray,
    p_relief: float | None = None,
    method: str = "RK45",
    rtol: float = 1e-6,
) -> np.ndarray:
    """As :func:`closed_loop`, with the plant as a python-control ``nlsys`` integrated by
    ``control.input_output_response`` over each sample interval (absolute tolerance ``rtol`` x
    :func:`state_scale`)."""
    kw = {"rtol": rtol, "atol": rtol * state_scale()}
    systems: dict[str, control.NonlinearIOSystem] = {}

    def integrate(f, s, cmd, ts):
        sys = systems.get("plant")
        if sys is None:
            sys = systems["plant"] = control.nlsys(
                lambda t, x, u, _p: f(t, x, float(u[0])),
                None,
                inputs=1,
                states=6,
                outputs=6,
                name="force_servo",
            )
        res = control.input_output_response(
            sys, [0.0, ts], U=cmd, X0=s, solve_ivp_method=method, solve_ivp_kwargs=kw
        )
        return np.asarray(res.states)[:, -1].copy()

    return _sampled_loop(params, controller, force_ref, p_relief, integrate)
