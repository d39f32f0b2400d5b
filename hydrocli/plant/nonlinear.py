"""Nonlinear force-servo simulator: valve-controlled symmetric cylinder, relief-valve supply.

Model (SI, gauge pressures, tank at 0 Pa)
-----------------------------------------
State per scenario ``[x_v, p1, p2, x, v, p_s]``:

* spool: ``tau_v dx_v/dt = sat(i/i_n) - x_v`` with ``i = sat(K_a u, +-i_max)``
  (``tau_v = 0``: ``x_v`` follows the command instantly, the paper's pure gain);
* critically-centred 4-way valve: each metering edge is a turbulent orifice
  ``q = K_v |x_v| f(dp)`` with ``f(dp) = dp / (dp^2 + dp_tr^2)^(1/4)`` (``sign(dp) sqrt|dp|``
  regularised near ``dp = 0``), in series with the supply line (``k_s q^2``) on the P edges
  and the return line (``k_r q^2``) on the T edges -- two turbulent restrictions in series
  combine exactly into one with ``K = K_v x / sqrt(1 + k (K_v x)^2)``; plus laminar null
  leakage ``C_l dp`` on all four edges (gives ``K_c = C_l`` at null, as Eq. 3 intends);
* chambers ``V_{1,2} = V_0 +- A_p x`` with bulk modulus ``beta_e`` and cross leakage ``C_tp``;
* load ``m_t dv/dt = A_p (p1 - p2) - B_p v - K x`` plus stiff end stops at ``+-x_max``;
* supply node ``(V_s / beta_s) dp_s/dt = Q_pump - C_pump p_s - K_rv (p_s - p_relief)^+ - q_P``:
  a gear pump through a direct relief valve with pressure override.  Its pressure is what
  limits the force: a force above ``A_p p_s`` cannot be reached.

The plant is integrated with a fixed-step classic RK4 compiled with numba (``cache=True``);
the controller (paper Eq. 19, incremental PID on the sensor-volt error) runs once per sample
and its output is held between samples.  Scenarios are independent, so results do not depend
on the number of threads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from hydrocli.plant.params import PIDSettings, PlantParams

__all__ = [
    "SimResult",
    "pack",
    "settled_supply_pressure",
    "cracking_for_supply",
    "max_force",
    "initial_state",
    "rhs",
    "opening_command",
    "advance",
    "substeps",
    "simulate_closed_loop",
    "simulate_open_loop",
    "NonlinearPlant",
]

# Packed parameter vector (one row per scenario) -- numba kernels index it by these constants.
(
    _AP,
    _XMAX,
    _V0,
    _BETA,
    _M,
    _B,
    _K,
    _CTP,
    _KV,
    _CL,
    _DPTR,
    _TAUV,
    _IN,
    _IMAX,
    _KA,
    _KFF,
    _QP,
    _CP,
    _PREL,
    _KRV,
    _VS,
    _BETAS,
    _KS,
    _KR,
    _KSTOP,
    _BSTOP,
) = range(26)
_NPAR = 26
_NSTATE = 6
#: Default largest integrator step [s]; the accuracy test shows <= 1 N force error at this step.
DT_MAX = 2.5e-4


@dataclass
class SimResult:
    """Recorded signals, shaped ``(n_scenarios, n_samples)`` at the sample period.

    Each sample holds the state at ``t[k]`` and the command applied over ``[t[k], t[k+1])``.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times [s], ``(n_samples,)``.
    force : numpy.ndarray
        Actuator force [N].
    force_meas : numpy.ndarray
        Measured force (with sensor noise) [N].
    u : numpy.ndarray
        Controller output, the amplifier input [V].
    x_v : numpy.ndarray
        Normalised spool opening [-], in [-1, 1].
    p1, p2 : numpy.ndarray
        Chamber pressures [Pa].
    p_s : numpy.ndarray
        Supply pressure [Pa].
    x : numpy.ndarray
        Piston position [m].
    v : numpy.ndarray
        Piston velocity [m/s].
    reachable : numpy.ndarray
        Per scenario, whether the supply can give the commanded force (bool).
    """

    t: np.ndarray
    force: np.ndarray
    force_meas: np.ndarray
    u: np.ndarray
    x_v: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    p_s: np.ndarray
    x: np.ndarray
    v: np.ndarray
    reachable: np.ndarray


# --------------------------------------------------------------------------- parameters
def pack(params: PlantParams, p_relief: np.ndarray | float | None = None, n: int = 1) -> np.ndarray:
    """Pack the parameters into an ``(n, 26)`` array, one row per scenario.

    Parameters
    ----------
    params : hydrocli.plant.params.PlantParams
        The plant (SI units).
    p_relief : float or numpy.ndarray, optional
        Relief cracking pressure [Pa], one per scenario or shared (default ``params.p_relief``).
    n : int, optional
        Number of scenarios (rows).

    Returns
    -------
    numpy.ndarray
        ``(n, 26)`` float64, the layout the compiled kernels read.
    """
    p = params
    # end stops: a stiff spring (10x the hydraulic stiffness) with near-critical damping
    k_stop = 10.0 * (p.K_h + p.K)
    row = np.array(
        [
            p.A_p,
            p.x_max,
            p.V_0,
            p.beta_e,
            p.m_t,
            p.B_p,
            p.K,
            p.C_tp,
            p.K_v,
            p.C_l,
            p.dp_tr,
            p.tau_v,
            p.i_n,
            p.i_max,
            p.K_a,
            p.K_fF,
            p.Q_pump,
            p.C_pump,
            p.p_relief,
            p.K_rv,
            p.V_s,
            p.beta_s,
            p.k_s,
            p.k_r,
            k_stop,
            2.0 * math.sqrt(k_stop * p.m_t),
        ],
        dtype=np.float64,
    )
    rows = np.tile(row, (n, 1))
    if p_relief is not None:
        rows[:, _PREL] = np.broadcast_to(np.asarray(p_relief, dtype=np.float64), (n,))
    return rows


def settled_supply_pressure(params: PlantParams, p_relief: np.ndarray | float | None = None):
    """Supply pressure with the valve closed: pump flow balanced by losses and relief flow.

    This is the highest pressure the supply can hold at (near) zero valve flow, so
    ``A_p * settled_supply_pressure`` is the largest reachable static force.

    Parameters
    ----------
    params : hydrocli.plant.params.PlantParams
        The plant (SI units).
    p_relief : float or numpy.ndarray, optional
        Relief cracking pressure [Pa], one per scenario or shared (default ``params.p_relief``).

    Returns
    -------
    float or numpy.ndarray
        Settled supply pressure [Pa], shaped as ``p_relief``.
    """
    p = params
    pr = np.asarray(p.p_relief if p_relief is None else p_relief, dtype=float)
    # the closed critically-centred valve still draws its null leakage, C_l p_s in total
    loss = p.C_pump + p.C_l
    closed = p.Q_pump / loss if loss > 0 else np.inf
    over = (p.Q_pump + p.K_rv * pr) / (loss + p.K_rv)
    return np.where(closed <= pr, closed, over)


def cracking_for_supply(params: PlantParams, p_s: np.ndarray | float) -> np.ndarray:
    """Relief cracking setting whose settled (valve-closed) supply pressure is ``p_s``.

    Inverse of :func:`settled_supply_pressure`: the paper's "relief valve operating
    pressure" is what the gauge shows with the pump flow passing the relief, i.e. the
    cracking setting plus the override at that flow.  Settings the pump cannot reach are
    returned unchanged (the relief then stays shut and ``p_s`` is pump-limited).

    Parameters
    ----------
    params : hydrocli.plant.params.PlantParams
        The plant (SI units).
    p_s : float or numpy.ndarray
        Wanted settled supply pressure(s) [Pa].

    Returns
    -------
    numpy.ndarray
        Relief cracking pressure(s) [Pa].
    """
    p = params
    ps = np.asarray(p_s, dtype=float)
    over_flow = p.Q_pump - (p.C_pump + p.C_l) * ps
    return np.where(over_flow > 0, ps - over_flow / p.K_rv if p.K_rv > 0 else ps, ps)


def max_force(params: PlantParams, p_relief: np.ndarray | float | None = None):
    """Largest static force the supply can give, ``A_p p_s`` at the settled supply pressure [N].

    Parameters
    ----------
    params : hydrocli.plant.params.PlantParams
        The plant (SI units).
    p_relief : float or numpy.ndarray, optional
        Relief cracking pressure [Pa], one per scenario or shared (default ``params.p_relief``).

    Returns
    -------
    float or numpy.ndarray
        Force [N], shaped as ``p_relief``.
    """
    return params.A_p * settled_supply_pressure(params, p_relief)


def initial_state(params: PlantParams, p_relief: np.ndarray | float | None = None, n: int = 1):
    """Settled state with the valve closed: ``p1 = p2 = p_s/2`` (null-leakage balance).

    Parameters
    ----------
    params : hydrocli.plant.params.PlantParams
        The plant (SI units).
    p_relief : float or numpy.ndarray, optional
        Relief cracking pressure [Pa], one per scenario or shared (default ``params.p_relief``).
    n : int, optional
        Number of scenarios.

    Returns
    -------
    numpy.ndarray
        ``(n, 6)`` states ``[x_v, p1, p2, x, v, p_s]`` (SI).
    """
    ps = np.broadcast_to(settled_supply_pressure(params, p_relief), (n,))
    s = np.zeros((n, _NSTATE))
    s[:, 1] = s[:, 2] = 0.5 * ps
    s[:, 5] = ps
    return s


# --------------------------------------------------------------------------- kernels
@numba.njit(cache=True, inline="always")
def _f(dp, dp_tr):
    # sign(dp) sqrt|dp|, smoothly laminar for |dp| << dp_tr (finite slope 1/sqrt(dp_tr))
    return dp / math.sqrt(math.sqrt(dp * dp + dp_tr * dp_tr))


@numba.njit(cache=True, inline="always")
def _series(kx, k_line):
    # turbulent orifice kx in series with a line loss dp = k q^2: one equivalent orifice
    return kx / math.sqrt(1.0 + k_line * kx * kx)


@numba.njit(cache=True)
def rhs(s, cmd, par, out):
    """Time derivative of the state ``s`` for the opening command ``cmd`` (in [-1, 1])."""
    xv, p1, p2, x, v, ps = s[0], s[1], s[2], s[3], s[4], s[5]
    ap, dptr, cl = par[_AP], par[_DPTR], par[_CL]
    tau = par[_TAUV]
    if tau > 0.0:
        out[0] = (cmd - xv) / tau
    else:
        out[0] = 0.0
        xv = cmd
    kx = par[_KV] * abs(xv)
    ks = _series(kx, par[_KS])
    kr = _series(kx, par[_KR])
    if xv >= 0.0:
        qp = ks * _f(ps - p1, dptr)  # P -> A
        q1 = qp
        q2 = -kr * _f(p2, dptr)  # B -> T
    else:
        qp = ks * _f(ps - p2, dptr)  # P -> B
        q2 = qp
        q1 = -kr * _f(p1, dptr)  # A -> T
    # laminar null leakage on all four edges
    q1 += cl * (ps - p1) - cl * p1
    q2 += cl * (ps - p2) - cl * p2
    qp += cl * (2.0 * ps - p1 - p2)
    qx = par[_CTP] * (p1 - p2)
    v1 = par[_V0] + ap * x
    v2 = par[_V0] - ap * x
    out[1] = par[_BETA] / v1 * (q1 - ap * v - qx)
    out[2] = par[_BETA] / v2 * (q2 + ap * v + qx)
    f_stop = 0.0
    if x > par[_XMAX]:
        f_stop = -par[_KSTOP] * (x - par[_XMAX]) - par[_BSTOP] * v
    elif x < -par[_XMAX]:
        f_stop = -par[_KSTOP] * (x + par[_XMAX]) - par[_BSTOP] * v
    out[3] = v
    out[4] = (ap * (p1 - p2) - par[_B] * v - par[_K] * x + f_stop) / par[_M]
    q_rv = par[_KRV] * (ps - par[_PREL]) if ps > par[_PREL] else 0.0
    out[5] = par[_BETAS] / par[_VS] * (par[_QP] - par[_CP] * ps - q_rv - qp)


@numba.njit(cache=True)
def _rk4(s, cmd, par, dt, n_steps, k1, k2, k3, k4, tmp):
    for _ in range(n_steps):
        rhs(s, cmd, par, k1)
        for j in range(_NSTATE):
            tmp[j] = s[j] + 0.5 * dt * k1[j]
        rhs(tmp, cmd, par, k2)
        for j in range(_NSTATE):
            tmp[j] = s[j] + 0.5 * dt * k2[j]
        rhs(tmp, cmd, par, k3)
        for j in range(_NSTATE):
            tmp[j] = s[j] + dt * k3[j]
        rhs(tmp, cmd, par, k4)
        for j in range(_NSTATE):
            s[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    if par[_TAUV] <= 0.0:
        s[0] = cmd


@numba.njit(cache=True)
def opening_command(u, par):
    """Amplifier chain: volts -> current (limited to i_max) -> opening i/i_n in [-1, 1]."""
    i = par[_KA] * u
    imax = par[_IMAX]
    i = min(max(i, -imax), imax)
    return min(max(i / par[_IN], -1.0), 1.0)


@numba.njit(cache=True)
def advance(s, u, par, dt, n_steps):
    """Integrate one state ``s`` in place: ``n_steps`` of ``dt`` at command ``u`` [V]."""
    k1 = np.empty(_NSTATE)
    k2 = np.empty(_NSTATE)
    k3 = np.empty(_NSTATE)
    k4 = np.empty(_NSTATE)
    tmp = np.empty(_NSTATE)
    _rk4(s, opening_command(u, par), par, dt, n_steps, k1, k2, k3, k4, tmp)


@numba.njit(cache=True)
def _record(rec, i, k, s, par, u, noise):
    f = par[_AP] * (s[1] - s[2])
    rec[0, i, k] = f
    rec[1, i, k] = f + noise
    rec[2, i, k] = u
    rec[3, i, k] = s[0] if par[_TAUV] > 0.0 else opening_command(u, par)
    rec[4, i, k] = s[1]
    rec[5, i, k] = s[2]
    rec[6, i, k] = s[5]
    rec[7, i, k] = s[3]
    rec[8, i, k] = s[4]


@numba.njit(cache=True, parallel=True)
def _closed_loop(state0, par, ref, noise, gains, dt, n_sub):
    """Batch closed loop: ``gains = [kp, ki, kd, u_limit, alpha_d]``; returns (9, n, N) records."""
    n, N = ref.shape
    rec = np.empty((9, n, N))
    for i in numba.prange(n):
        s = state0[i].copy()
        p = par[i]
        k1 = np.empty(_NSTATE)
        k2 = np.empty(_NSTATE)
        k3 = np.empty(_NSTATE)
        k4 = np.empty(_NSTATE)
        tmp = np.empty(_NSTATE)
        kp, ki, kd, ulim, alpha = gains[0], gains[1], gains[2], gains[3], gains[4]
        # history zeroed (u, e, d at k-1 = 0): the loop was at rest with zero error, as
        # hydrocli.control.pid.PID.reset does -- a step at k = 0 gets its proportional kick
        u = 0.0
        e1 = 0.0
        d1 = 0.0
        for k in range(N):
            fm = p[_AP] * (s[1] - s[2]) + noise[i, k]
            e = p[_KFF] * (ref[i, k] - fm)  # sensor-volt error
            # Eq. 19 with an optional first-order filter on the difference term and
            # conditional integration (the anti-windup of hydrocli.control.pid.PID.update):
            # the integral increment is skipped when it would push a saturated output further
            d = alpha * d1 + (1.0 - alpha) * (e - e1)
            v = u + kp * (e - e1) + kd * (d - d1)
            vi = v + ki * e
            if not ((vi > ulim and e > 0.0) or (vi < -ulim and e < 0.0)):
                v = vi
            u = v
            e1 = e
            d1 = d
            out = min(max(v, -ulim), ulim)
            _record(rec, i, k, s, p, out, noise[i, k])
            _rk4(s, opening_command(out, p), p, dt, n_sub, k1, k2, k3, k4, tmp)
    return rec


@numba.njit(cache=True, parallel=True)
def _open_loop(state0, par, u, noise, dt, n_sub):
    n, N = u.shape
    rec = np.empty((9, n, N))
    for i in numba.prange(n):
        s = state0[i].copy()
        p = par[i]
        k1 = np.empty(_NSTATE)
        k2 = np.empty(_NSTATE)
        k3 = np.empty(_NSTATE)
        k4 = np.empty(_NSTATE)
        tmp = np.empty(_NSTATE)
        for k in range(N):
            _record(rec, i, k, s, p, u[i, k], noise[i, k])
            _rk4(s, opening_command(u[i, k], p), p, dt, n_sub, k1, k2, k3, k4, tmp)
    return rec


# --------------------------------------------------------------------------- public API
def substeps(sample_time: float, dt: float | None = None) -> tuple[float, int]:
    """Integrator step and substeps per sample: the largest step <= ``dt`` dividing the sample.

    Parameters
    ----------
    sample_time : float
        Sample period [s].
    dt : float, optional
        Largest integrator step [s] (default the module's ``DT_MAX``).

    Returns
    -------
    h : float
        Integrator step [s].
    n_sub : int
        Steps per sample.

    Raises
    ------
    ValueError
        If ``dt`` or ``sample_time`` is not positive.
    """
    dt_max = DT_MAX if dt is None else float(dt)
    if dt_max <= 0 or sample_time <= 0:
        raise ValueError("dt and sample_time must be positive")
    n_sub = max(1, math.ceil(sample_time / dt_max - 1e-9))
    return sample_time / n_sub, n_sub


def _batch(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2:
        raise ValueError(f"expected a (n_scenarios, n_samples) array, got shape {a.shape}")
    return np.ascontiguousarray(a)


def _noise(shape, noise_std: float, rng: np.random.Generator | None) -> np.ndarray:
    if noise_std <= 0:
        return np.zeros(shape)
    rng = np.random.default_rng() if rng is None else rng
    return rng.normal(0.0, noise_std, shape)


def _result(rec: np.ndarray, sample_time: float, reachable: np.ndarray) -> SimResult:
    n_samples = rec.shape[2]
    t = np.arange(n_samples) * sample_time
    force, force_meas, u, x_v, p1, p2, p_s, x, v = rec  # the 9 recorded rows, in order
    return SimResult(t, force, force_meas, u, x_v, p1, p2, p_s, x, v, reachable)


def _scenarios(params, p_relief, n):
    pr = params.p_relief if p_relief is None else p_relief
    pr = np.broadcast_to(np.asarray(pr, dtype=float), (n,)).copy()
    return pack(params, pr, n), initial_state(params, pr, n), pr


def simulate_closed_loop(
    params: PlantParams,
    controller: PIDSettings,
    force_ref: np.ndarray,
    p_relief: np.ndarray | float | None = None,
    dt: float | None = None,
    noise_std: float = 0.0,
    rng: np.random.Generator | None = None,
    noise: np.ndarray | None = None,
) -> SimResult:
    """Closed-loop force control of a batch of scenarios from the settled (valve-closed) state.

    Parameters
    ----------
    params : PlantParams
    controller : PIDSettings
        Incremental PID of Eq. 19: per-sample gains on the sensor-volt error, output in volts
        to the amplifier, clamped to ``+-output_limit``, conditional-integration anti-windup
        (the same arithmetic as :meth:`hydrocli.control.pid.PID.update`); run every
        ``sample_time``.
    force_ref : ndarray
        ``(n_scenarios, n_samples)`` or ``(n_samples,)`` reference force [N], held per sample.
    p_relief : float or ndarray, optional
        Relief setting per scenario [Pa] (default ``params.p_relief``).
    dt : float, optional
        Largest integrator step [s] (default :data:`DT_MAX`, <= 1 N force error).
    noise_std : float
        Force-sensor noise standard deviation [N] (seen by the controller and recorded in
        ``force_meas``).
    rng : numpy.random.Generator, optional
        Source of the noise.
    noise : ndarray, optional
        The sensor noise itself [N], shaped like ``force_ref`` (overrides ``noise_std``):
        for callers that draw it before splitting scenarios into batches.
    """
    ref = _batch(force_ref)
    n = ref.shape[0]
    par, s0, pr = _scenarios(params, p_relief, n)
    ts = float(controller.sample_time)
    h, n_sub = substeps(ts, dt)
    tf = float(controller.derivative_filter)
    alpha = tf / (tf + ts) if tf > 0 else 0.0
    gains = np.array([controller.kp, controller.ki, controller.kd, controller.output_limit, alpha])
    if noise is None:
        noise = _noise(ref.shape, noise_std, rng)
    else:
        noise = np.ascontiguousarray(np.broadcast_to(np.asarray(noise, dtype=float), ref.shape))
    rec = _closed_loop(s0, par, ref, noise, gains, h, n_sub)
    reachable = np.max(np.abs(ref), axis=1) <= max_force(params, pr)
    return _result(rec, ts, reachable)


def simulate_open_loop(
    params: PlantParams,
    u: np.ndarray,
    sample_time: float,
    p_relief: np.ndarray | float | None = None,
    dt: float | None = None,
    noise_std: float = 0.0,
    rng: np.random.Generator | None = None,
) -> SimResult:
    """Response to valve-command volts held per sample, from the settled state.

    ``reachable`` is all True here (there is no force command to compare against).

    Parameters
    ----------
    params : hydrocli.plant.params.PlantParams
        The plant (SI units).
    u : numpy.ndarray
        Amplifier input [V] per sample, ``(n_samples,)`` or ``(n_scenarios, n_samples)``.
    sample_time : float
        Sample period [s].
    p_relief : float or numpy.ndarray, optional
        Relief cracking pressure [Pa], one per scenario or shared (default ``params.p_relief``).
    dt : float, optional
        Largest integrator step [s].
    noise_std : float, optional
        Force-sensor noise standard deviation [N] added to ``force_meas``.
    rng : numpy.random.Generator, optional
        Source of the noise (default a fresh unseeded generator).
    """
    ub = _batch(u)
    n = ub.shape[0]
    par, s0, _ = _scenarios(params, p_relief, n)
    h, n_sub = substeps(sample_time, dt)
    rec = _open_loop(s0, par, ub, _noise(ub.shape, noise_std, rng), h, n_sub)
    return _result(rec, sample_time, np.ones(n, dtype=bool))


class NonlinearPlant:
    """One scenario stepped interval by interval (the bench's simulator target).

    Parameters
    ----------
    params : PlantParams
        The plant (SI units).
    p_relief : float, optional
        Relief setting [Pa] (default ``params.p_relief``).
    dt : float, optional
        Largest integrator step [s].
    """

    def __init__(self, params: PlantParams, p_relief: float | None = None, dt: float | None = None):
        self.params = params
        self.p_relief = float(params.p_relief if p_relief is None else p_relief)
        self.dt_max = DT_MAX if dt is None else float(dt)
        self._par = pack(params, self.p_relief, 1)[0]
        self.reset()

    def reset(self) -> None:
        """Back to the settled state: valve closed, supply at its relief-set pressure."""
        self.state = initial_state(self.params, self.p_relief, 1)[0]
        self._u = 0.0

    def advance(self, u_volts: float, duration: float) -> dict[str, float]:
        """Hold the command ``u_volts`` [V] for ``duration`` [s]; return the new state.

        Parameters
        ----------
        u_volts : float
            Amplifier input [V].
        duration : float
            How long it is held [s]; 0 only reports the state.

        Returns
        -------
        dict
            ``force`` [N], ``p1``, ``p2``, ``p_s`` [Pa], ``x`` [m], ``v`` [m/s], ``x_v`` [-].
        """
        self._u = float(u_volts)
        if duration > 0:
            h, n = substeps(float(duration), self.dt_max)
            advance(self.state, self._u, self._par, h, n)
        return self.snapshot()

    def snapshot(self) -> dict[str, float]:
        """The current state as named quantities."""
        s, p = self.state, self.params
        x_v = s[0] if p.tau_v > 0 else float(opening_command(self._u, self._par))
        return {
            "force": float(p.A_p * (s[1] - s[2])),
            "p1": float(s[1]),
            "p2": float(s[2]),
            "p_s": float(s[5]),
            "x": float(s[3]),
            "v": float(s[4]),
            "x_v": float(x_v),
        }
