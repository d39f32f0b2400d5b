"""Fixed-gain PID design on a linear model: optimised baseline and stability margins.

:func:`optimise_pid` finds per-sample gains (Eq. 19) and, if asked, the derivative filter's
time constant that minimise the ITAE of the sampled unit-step response, with penalties for
overshoot, control effort (peak |u|), sensor-noise amplification (:func:`noise_gain`, the
RMS of u per RMS of white sensor noise) and poorly damped closed-loop poles, and a
closed-loop stability check: a global search
(:func:`scipy.optimize.differential_evolution`, seeded) over log-parameters, polished by
Nelder-Mead.  :func:`hf_gain` is the controller's gain at the Nyquist frequency,
|C(z = -1)|.  :func:`loop_margins` gives gain and phase margins of the sampled loop
``C(z) G_zoh(z)`` with :func:`control.stability_margins`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
from scipy import optimize

from hydrocli.control import design_kernels as dk
from hydrocli.control.closed_loop import step_response
from hydrocli.control.design_kernels import grid_margins_many, noise_gain_estimate
from hydrocli.control.metrics import step_metrics
from hydrocli.control.pid import PID, discretise_plant
from hydrocli.plant.linear import LinearModel, zoh

__all__ = [
    "loop_tf",
    "closed_loop_matrix",
    "closed_loop_poles",
    "closed_loop_stable",
    "worst_damping",
    "loop_margins",
    "margins_on_grid",
    "margins_on_grid_batch",
    "margins_on_grid_many",
    "noise_gain",
    "hf_gain",
    "OptimisedPID",
    "step_cost",
    "optimise_pid",
]

#: Penalty weight per unit of constraint violation (relative to the ITAE of a sluggish loop).
PENALTY = 10.0


def _tf(model: Any) -> control.TransferFunction:
    return model.tf() if isinstance(model, LinearModel) else control.tf(model)


def loop_tf(model: Any, pid: PID) -> control.TransferFunction:
    """Open loop L(z) = C(z) G(z) with G sampled by a zero-order hold at the PID's T_s.

    Parameters
    ----------
    model, pid : LinearModel or control.TransferFunction, PID
        Continuous plant, controller output [V] -> sensor voltage [V]; the controller
        (per-sample gains, sample time T_s [s]).

    Returns
    -------
    control.TransferFunction
        Discrete-time open loop, sample time T_s.
    """
    g = control.ss2tf(zoh(_tf(model), pid.sample_time))
    return pid.tf_discrete() * g


def closed_loop_matrix(plant: tuple, pid: PID) -> np.ndarray:
    """State matrix of the sampled loop over [x, u(k-1), e(k-1), d(k-1)] (r = 0, D ignored).

    From Eq. 19 with the filtered derivative: e = -C x,
    u = u1 + (kp + ki + kd(1-a)) e - (kp + kd(1-a)) e1 - kd(1-a) d1.  With a computation
    delay (``pid.delay == 1``) the state gains the held output h: the plant is driven by h and
    h(k+1) = u(k).

    Parameters
    ----------
    plant, pid : tuple, PID
        ZOH-sampled plant ``(A, B, C, D)`` at the PID's sample time; the controller.

    Returns
    -------
    numpy.ndarray
        ``(n + 3 + delay, n + 3 + delay)`` state matrix of the unsaturated closed loop.
    """
    A, B, C, _ = plant
    n = A.shape[0]
    m = n + 3 + pid.delay
    kp, ki, kd = pid.gains
    a = pid.alpha
    ce, ce1, cd1 = kp + ki + kd * (1 - a), -(kp + kd * (1 - a)), -kd * (1 - a)
    u_row = np.concatenate([-ce * C, [1.0, ce1, cd1], np.zeros(pid.delay)])  # u(k)
    e_row = np.concatenate([-C, np.zeros(3 + pid.delay)])
    d_row = a * np.eye(1, m, n + 2)[0] + (1 - a) * (e_row - np.eye(1, m, n + 1)[0])
    M = np.zeros((m, m))
    M[:n, :n] = A
    if pid.delay:
        M[:n, n + 3] = B
        M[n + 3] = u_row
    else:
        M[:n] += np.outer(B, u_row)
    M[n], M[n + 1], M[n + 2] = u_row, e_row, d_row
    return M


def _closed_loop_matrices(plants: Sequence[tuple], pid: PID) -> np.ndarray:
    """:func:`closed_loop_matrix` of many plants of one state size, ``(plants, m, m)``.

    The same elementwise arithmetic, broadcast over the plants (so the same numbers).
    """
    A = np.array([p[0] for p in plants], dtype=float)
    B = np.array([p[1] for p in plants], dtype=float)
    C = np.array([p[2] for p in plants], dtype=float)
    rows, n = B.shape
    d = pid.delay
    m = n + 3 + d
    kp, ki, kd = pid.gains
    a = pid.alpha
    ce, ce1, cd1 = kp + ki + kd * (1 - a), -(kp + kd * (1 - a)), -kd * (1 - a)
    u_row = np.concatenate([-ce * C, np.tile([1.0, ce1, cd1], (rows, 1)), np.zeros((rows, d))], 1)
    e_row = np.concatenate([-C, np.zeros((rows, 3 + d))], axis=1)
    d_row = a * np.eye(1, m, n + 2) + (1 - a) * (e_row - np.eye(1, m, n + 1))
    M = np.zeros((rows, m, m))
    M[:, :n, :n] = A
    if d:
        M[:, :n, n + 3] = B
        M[:, n + 3] = u_row
    else:
        M[:, :n] += B[:, :, None] * u_row[:, None, :]
    M[:, n], M[:, n + 1], M[:, n + 2] = u_row, e_row, d_row
    return M


def closed_loop_poles(model: Any, pid: PID) -> np.ndarray:
    """Closed-loop poles in z (linear, unsaturated loop; the extra z = 0 poles included).

    Parameters
    ----------
    model, pid : LinearModel or control.TransferFunction, PID
        Continuous plant, controller output [V] -> sensor voltage [V]; the controller
        (per-sample gains, sample time T_s [s]).
        A ZOH-sampled ``(A, B, C, D)`` tuple is used as is.

    Returns
    -------
    numpy.ndarray
        Complex poles in the z-plane.
    """
    return np.linalg.eigvals(closed_loop_matrix(discretise_plant(model, pid.sample_time), pid))


def closed_loop_stable(model: Any, pid: PID) -> bool:
    """All closed-loop poles strictly inside the unit circle (linear, unsaturated loop).

    Parameters
    ----------
    model, pid : LinearModel or control.TransferFunction, PID
        Continuous plant, controller output [V] -> sensor voltage [V]; the controller
        (per-sample gains, sample time T_s [s]).

    Returns
    -------
    bool
    """
    return bool(np.all(np.abs(closed_loop_poles(model, pid)) < 1.0 - 1e-9))


def noise_gain(model: Any, pid: PID) -> float:
    """RMS controller output per RMS of white sensor noise: the H2 norm of -C/(1 + C G) [V/V].

    From the closed-loop state matrix (:func:`closed_loop_matrix`) and its controllability
    Gramian (the discrete Lyapunov equation, summed by doubling); linear, unsaturated loop;
    ``inf`` for an unstable loop.  Multiply by the sensor-noise std [V] for the output noise.

    Parameters
    ----------
    model, pid : LinearModel or control.TransferFunction, PID
        Continuous plant, controller output [V] -> sensor voltage [V]; the controller
        (per-sample gains, sample time T_s [s]).
        A ZOH-sampled ``(A, B, C, D)`` tuple is used as is.

    Returns
    -------
    float
    """
    plant = discretise_plant(model, pid.sample_time)
    M = closed_loop_matrix(plant, pid)
    if not np.all(np.abs(np.linalg.eigvals(M)) < 1.0 - 1e-9):
        return math.inf
    return _noise_gain(plant, pid, M)


def _noise_gain(plant: tuple, pid: PID, M: np.ndarray, gramian: Any = None) -> float:
    """:func:`noise_gain` of a stable loop with state matrix ``M`` (``gramian``: its sum)."""
    A, B, C, _ = plant
    n = A.shape[0]
    kp, ki, kd = pid.gains
    a = pid.alpha
    ce = kp + ki + kd * (1 - a)
    b = np.zeros(M.shape[0])  # d state(k+1) / d noise(k): the noise enters as e = -C x - n
    b[n], b[n + 1], b[n + 2] = -ce, -1.0, -(1.0 - a)
    if pid.delay:
        b[n + 3] = -ce
    else:
        b[:n] = -ce * B
    W = (gramian or _gramian)(M, np.outer(b, b))
    c = M[n]  # u(k) as a function of the state, plus -ce n(k) directly
    return float(math.sqrt(max(0.0, ce * ce + c @ W @ c)))


def _gramian(M: np.ndarray, Q: np.ndarray, iterations: int = 40) -> np.ndarray:
    """sum_k M^k Q M'^k by doubling (W <- W + P W P', P <- P P).

    Accurate with poles near z = 1, where a direct Lyapunov solve is ill-conditioned.
    """
    W, P = Q.copy(), M.copy()
    for _ in range(iterations):
        W = W + P @ W @ P.T
        P = P @ P
        if not np.any(P):
            break
        if np.max(np.abs(P)) < 1e-17:
            break
    return W


def hf_gain(pid: PID) -> float:
    """The controller's gain at the Nyquist frequency, |C(z = -1)| [V/V].

    ``kp + ki / 2 + 2 kd (1 - a) / (1 + a)`` for Eq. 19 with the filtered derivative: what the
    sensor noise near the Nyquist frequency sees.

    Parameters
    ----------
    pid : hydrocli.control.pid.PID
        The controller.

    Returns
    -------
    float
    """
    kp, ki, kd = pid.gains
    a = pid.alpha
    return float(abs(kp + ki / 2.0 + 2.0 * kd * (1.0 - a) / (1.0 + a)))


def worst_damping(poles_z: np.ndarray, sample_time: float) -> float:
    """Smallest damping ratio [-] of the poles' continuous equivalents s = ln(z) / T_s.

    Catches what ITAE alone rewards: a pole near z = -1 (the loop chattering at the Nyquist
    frequency) has a damping ratio near zero even when the loop is stable.  1 when all poles
    are at z = 0.

    Parameters
    ----------
    poles_z, sample_time : numpy.ndarray, float
        Discrete-time poles; T_s [s].

    Returns
    -------
    float
    """
    z = poles_z[np.abs(poles_z) > 1e-9].astype(complex)
    if z.size == 0:
        return 1.0
    sp = np.log(z) / sample_time
    return float(np.min(-sp.real / np.abs(sp)))


def loop_margins(model: Any, pid: PID) -> dict[str, Any]:
    """Gain margin [dB], phase margin [deg], their crossover frequencies [rad/s], stability.

    Infinite margins (no crossing) are reported as ``None``; JSON-able.

    Parameters
    ----------
    model, pid : LinearModel or control.TransferFunction, PID
        Continuous plant, controller output [V] -> sensor voltage [V]; the controller
        (per-sample gains, sample time T_s [s]).

    Returns
    -------
    dict
        ``gain_margin_db`` (gain may rise), ``lower_gain_margin_db`` (may fall),
        ``phase_crossover`` [rad/s], ``phase_margin_deg``, ``gain_crossover`` [rad/s], ``stable``.
    """
    L = loop_tf(model, pid)
    with warnings.catch_warnings():  # its 'poly' -> 'frd' fallback notice is not for users
        warnings.simplefilter("ignore", UserWarning)
        gms, pms, _sm, wpcs, wgcs, _wms = control.stability_margins(L, returnall=True)
    # The PID integrator on a near-integrating plant gives a -180 deg crossing at w -> 0
    # (a lower gain margin); the usual "gain margin" is how far the gain may *rise*.
    upper = [(g, w) for g, w in zip(gms, wpcs, strict=True) if g > 1.0 and w > 1e-9]
    # A sampled loop of relative degree 1 reaches -180 deg exactly at the Nyquist frequency,
    # where stability_margins does not look: check z = -1 directly.
    l_nyq = complex(L(-1.0))
    if l_nyq.real < 0.0 and abs(l_nyq.imag) < 1e-9 * max(1.0, abs(l_nyq)) and -l_nyq.real < 1:
        upper.append((-1.0 / l_nyq.real, math.pi / pid.sample_time))
    lower = [(g, w) for g, w in zip(gms, wpcs, strict=True) if 0.0 < g < 1.0]
    gm_up, w_up = min(upper) if upper else (math.inf, math.nan)
    gm_lo, _ = max(lower) if lower else (0.0, math.nan)
    pm_i = int(np.argmin(np.abs(pms))) if len(pms) else -1

    def num(x: float) -> float | None:
        return float(x) if np.isfinite(x) else None

    return {
        "gain_margin_db": num(20.0 * math.log10(gm_up)) if np.isfinite(gm_up) else None,
        "lower_gain_margin_db": num(20.0 * math.log10(gm_lo)) if gm_lo > 0 else None,
        "phase_crossover": num(w_up),
        "phase_margin_deg": num(pms[pm_i]) if pm_i >= 0 else None,
        "gain_crossover": num(wgcs[pm_i]) if pm_i >= 0 else None,
        "stable": closed_loop_stable(model, pid),
    }


def margins_on_grid(plant: tuple, pid: PID, points: int = 1000) -> tuple[float, float]:
    """Gain margin [dB] and phase margin [deg] of the sampled loop, on a frequency grid.

    A fast version of :func:`loop_margins` for Monte Carlo draws: ``L(e^{jwT})`` evaluated on
    ``points`` log-spaced frequencies up to the Nyquist frequency (the ZOH plant's state space,
    batched solves), crossings interpolated.  The gain margin is how far the gain may rise
    (the first -180 deg crossing above the gain crossover, or at Nyquist); the phase margin is
    the smallest over the 0 dB crossings.

    Parameters
    ----------
    plant, pid : tuple, PID
        ZOH-sampled ``(A, B, C, D)`` at the PID's sample time; the controller (its delay
        included).
    points : int, optional
        Grid size.

    Returns
    -------
    gain_margin_db, phase_margin_deg : float
        ``inf`` when there is no crossing; NaN when the closed loop is unstable.
    """
    return margins_on_grid_batch([plant], pid, points)[0]


def margins_on_grid_batch(
    plants: Sequence[tuple], pid: PID, points: int = 1000
) -> list[tuple[float, float]]:
    """:func:`margins_on_grid` of one controller on many plants (Monte Carlo draws).

    Parameters
    ----------
    plants, pid, points
        As :func:`margins_on_grid_many`, with one controller.

    Returns
    -------
    list of (float, float)
        Gain margin [dB] and phase margin [deg] of each plant, as :func:`margins_on_grid`.
    """
    return margins_on_grid_many(plants, [pid], points)[0]


def margins_on_grid_many(
    plants: Sequence[tuple], pids: Sequence[PID], points: int = 1000, compiled: bool = True
) -> list[list[tuple[float, float]]]:
    """:func:`margins_on_grid` of several controllers on many plants (Monte Carlo draws).

    The frequency grid, each controller's response and the plants' frequency responses are
    computed once -- a plant's response does not depend on the controller.  Compiled
    (:func:`hydrocli.control.design_kernels.grid_margins_many`, the default) or, with
    ``compiled=False``, the readable reference: the plants' responses in one stacked numpy
    solve, the crossings in :func:`_grid_margins` (the two agree to about 1e-13 relative,
    tested).

    Parameters
    ----------
    plants : sequence of tuple
        ZOH-sampled ``(A, B, C, D)`` of one state dimension, at the PIDs' sample time.
    pids : sequence of hydrocli.control.pid.PID
        The controllers (their delays included).
    points : int, optional
        Grid size.
    compiled : bool, optional
        Run the compiled kernel (default) or the Python reference.

    Returns
    -------
    list of list of (float, float)
        Per controller, the gain margin [dB] and phase margin [deg] of each plant.
    """
    stable: list[list[bool]] = [
        np.all(
            np.abs(np.linalg.eigvals(_closed_loop_matrices(plants, pid))) < 1.0 - 1e-9, axis=1
        ).tolist()
        if plants
        else []
        for pid in pids
    ]  # closed_loop_stable per plant: the same matrices and eigenvalues, stacked
    if compiled:
        return _margins_compiled(plants, pids, points, stable)
    responses: dict[float, tuple[np.ndarray, dict[int, np.ndarray]]] = {}
    for ts in dict.fromkeys(pid.sample_time for pid in pids):
        rows = sorted(
            {i for pid, ok in zip(pids, stable, strict=True) if pid.sample_time == ts
             for i, s in enumerate(ok) if s}
        )  # fmt: skip
        responses[ts] = _plant_responses(plants, rows, ts, points)
    out = []
    for pid, ok in zip(pids, stable, strict=True):
        z, G = responses[pid.sample_time]
        c, delay = _controller_response(pid, z)
        res = [(math.nan, math.nan)] * len(plants)
        for i, s in enumerate(ok):
            if s:
                _, _, C, D = plants[i]
                res[i] = _grid_margins(c * (G[i] @ C + D) * delay)
        out.append(res)
    return out


def _grid(ts: float, points: int) -> np.ndarray:
    """The grid ``z = e^{j w T_s}``: ``points`` log-spaced frequencies up to Nyquist."""
    w = np.geomspace(1e-2, math.pi / ts, points)
    return np.exp(1j * w * ts)


def _controller_response(pid: PID, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 19 with the filtered derivative, ``C(z)``, and the delay ``z^-d`` on the grid."""
    kp, ki, kd = pid.gains
    a = pid.alpha
    c = kp + ki * z / (z - 1.0) + kd * (1.0 - a) * (z - 1.0) / (z - a)
    return c, z ** (-pid.delay)


def _margins_compiled(
    plants: Sequence[tuple], pids: Sequence[PID], points: int, stable: list[list[bool]]
) -> list[list[tuple[float, float]]]:
    """:func:`margins_on_grid_many` in the compiled kernel, per sample time."""

    out: list[list[tuple[float, float]]] = [[] for _ in pids]
    for ts in dict.fromkeys(pid.sample_time for pid in pids):
        which = [k for k, pid in enumerate(pids) if pid.sample_time == ts]
        z = _grid(ts, points)
        cz = [_controller_response(pids[k], z) for k in which]
        res = grid_margins_many(
            list(plants),
            z,
            np.array([c for c, _ in cz]),
            np.array([d for _, d in cz]),
            np.array([stable[k] for k in which], dtype=bool).reshape(len(which), len(plants)),
        )
        for j, k in enumerate(which):
            out[k] = [(float(g), float(p)) for g, p in res[j]]
    return out


def _plant_responses(
    plants: Sequence[tuple], rows: list[int], ts: float, points: int
) -> tuple[np.ndarray, dict[int, np.ndarray]]:
    """The grid ``z`` and ``(zI - A)^-1 B`` of the plants ``rows``, in one stacked solve."""
    z = _grid(ts, points)
    if not rows:
        return z, {}
    n = plants[rows[0]][0].shape[0]
    A = np.array([plants[i][0] for i in rows])  # (plants, n, n)
    B = np.array([plants[i][1] for i in rows]).astype(complex)  # (plants, n)
    lhs = (z[:, None, None] * np.eye(n))[None] - A[:, None]  # broadcast, no per-plant copies
    rhs = np.broadcast_to(B[:, None, :, None], (len(rows), points, n, 1))
    G = np.linalg.solve(lhs, rhs)[..., 0]
    return z, {i: G[k] for k, i in enumerate(rows)}


def _grid_margins(L: np.ndarray) -> tuple[float, float]:
    """Gain and phase margin from the loop's response ``L`` on a rising frequency grid."""
    mag, ph = np.abs(L), np.unwrap(np.angle(L))
    pm = math.inf
    cross = np.flatnonzero((mag[:-1] - 1.0) * (mag[1:] - 1.0) <= 0.0)
    for i in cross:  # the smallest phase margin over the 0 dB crossings
        f = (1.0 - mag[i]) / (mag[i + 1] - mag[i]) if mag[i + 1] != mag[i] else 0.0
        p = math.degrees(ph[i] + f * (ph[i + 1] - ph[i])) + 180.0
        p = (p + 180.0) % 360.0 - 180.0
        pm = p if abs(p) < abs(pm) else pm
    gm = math.inf
    k = (ph + math.pi) / (2 * math.pi)  # -180 deg (mod 360) crossings: k integer
    turns = np.flatnonzero(np.floor(k[:-1]) != np.floor(k[1:]))
    start = cross[-1] if cross.size else 0
    above = [i for i in turns if i >= start]
    if above:
        i = above[0]
        target = math.floor(max(k[i], k[i + 1])) * 2 * math.pi - math.pi
        f = (target - ph[i]) / (ph[i + 1] - ph[i])
        m = mag[i] + f * (mag[i + 1] - mag[i])
        gm = -20.0 * math.log10(m) if m > 0 else math.inf
    elif abs((ph[-1] + math.pi) % (2 * math.pi)) < 1e-6 or abs(abs(L[-1].imag)) < 1e-9 * mag[-1]:
        if L[-1].real < 0:
            gm = -20.0 * math.log10(mag[-1])
    return float(gm), float(pm)


@dataclass
class OptimisedPID:
    """Result of :func:`optimise_pid` (scikit-learn style: learned values end in ``_``).

    Parameters
    ----------
    pid_ : hydrocli.control.pid.PID
        The best controller found.
    cost_ : float
        Its :func:`step_cost`.
    n_evaluations_ : int
        Cost evaluations the search used.
    """

    pid_: PID
    cost_: float
    n_evaluations_: int


def step_cost(
    model: Any,
    pid: PID,
    *,
    duration: float = 1.0,
    amplitude: float = 1.0,
    overshoot_max: float = 5.0,
    effort_max: float | None = None,
    damping_min: float = 0.0,
    noise_gain_max: float | None = None,
) -> float:
    """ITAE of the sampled step response plus penalties for overshoot, peak |u|, noise and
    damping.

    Unstable or non-finite responses cost ``inf``-like large values (so any optimiser avoids
    them); the penalty is linear in the violation so the search sees a slope.

    Parameters
    ----------
    model, pid : LinearModel or control.TransferFunction, PID
        Continuous plant, controller output [V] -> sensor voltage [V]; the controller
        (per-sample gains, sample time T_s [s]).
    duration, amplitude : float, optional
        Simulated time [s] and reference step [V].
    overshoot_max : float, optional
        Allowed overshoot [%] before the penalty starts.
    effort_max : float, optional
        Allowed peak |u| [V] (default: no limit beyond the output saturation).
    damping_min : float, optional
        Least damping ratio [-] of any closed-loop pole (:func:`worst_damping`).
    noise_gain_max : float, optional
        Allowed :func:`noise_gain` [V/V] (default: no limit).

    Returns
    -------
    float
        The cost (ITAE normalised by that of an output stuck at zero, plus penalties).
    """
    model = discretise_plant(model, pid.sample_time)
    if type(pid) is PID:  # compiled: the loop's matrix, step response and metrics at once
        M, m = dk.pid_cost_terms(model, pid, amplitude, duration)
    else:
        M, m = closed_loop_matrix(model, pid), None
    poles = np.linalg.eigvals(M)  # closed_loop_poles
    if not np.all(np.abs(poles) < 1.0 - 1e-9):
        return 1e6
    if type(pid) is not PID:
        out = step_response(model, pid, amplitude=amplitude, duration=duration)
        if np.all(np.isfinite(out["y"])):
            m = step_metrics(out["t"], out["y"], r=amplitude, u=out["u"])
    if m is None:  # not finite
        return 1e6
    scale = abs(amplitude) * duration**2 / 2.0  # ITAE of an output stuck at zero
    cost = m.itae / scale
    cost += PENALTY * max(0.0, m.overshoot - overshoot_max) / 100.0
    if effort_max is not None:
        cost += PENALTY * max(0.0, m.control_peak - effort_max) / effort_max
    if not m.settled:
        cost += PENALTY * 0.1
    if damping_min > 0.0:
        cost += PENALTY * max(0.0, damping_min - worst_damping(poles, pid.sample_time))
    if noise_gain_max is not None:
        cost += PENALTY * max(0.0, _noise_excess(model, pid, M, noise_gain_max)) / noise_gain_max
    return float(cost)


#: The compiled Gramian decides "within the noise limit" only this far inside it (it agrees
#: with :func:`_gramian` to about 1e-15 relative, tested to 1e-12).
_NOISE_MARGIN = 1e-9


def _noise_excess(plant: tuple, pid: PID, M: np.ndarray, limit: float) -> float:
    """``noise_gain - limit`` of a stable loop, or 0.0 when the gain is clearly within it.

    The compiled estimate (:func:`hydrocli.control.design_kernels.noise_gain_estimate`)
    settles the usual case, a gain well inside the limit, where the penalty is zero whatever
    the last bits;
    near or beyond the limit the penalty uses :func:`noise_gain`'s own numbers, so the cost
    is the reference's bit for bit.
    """

    kp, ki, kd = pid.gains
    a = pid.alpha
    B = np.ascontiguousarray(plant[1], dtype=float)
    if noise_gain_estimate(M, B, kp + ki + kd * (1 - a), a, pid.delay) <= limit * (
        1.0 - _NOISE_MARGIN
    ):
        return 0.0
    return _noise_gain(plant, pid, M) - limit


def optimise_pid(
    model: Any,
    sample_time: float,
    *,
    bounds: tuple[tuple[float, float], ...] = ((0.01, 100.0), (1e-5, 10.0), (1e-5, 10.0)),
    duration: float = 1.0,
    amplitude: float = 1.0,
    overshoot_max: float = 5.0,
    effort_max: float | None = None,
    damping_min: float = 0.3,
    output_limit: float = 24.0,
    derivative_filter: float = 0.0,
    seed: int = 0,
    maxiter: int = 30,
    popsize: int = 10,
    x0: tuple[float, float, float] | None = None,
    noise_gain_max: float | None = None,
    filter_bounds: tuple[float, float] | None = None,
    delay: int = 0,
) -> OptimisedPID:
    """Fixed (kp, ki, kd) per-sample gains minimising :func:`step_cost` on ``model``.

    Parameters
    ----------
    model, sample_time : LinearModel or TransferFunction, float
        Continuous plant (V -> V), sampled with a zero-order hold at the sample time [s].
    bounds : ((lo, hi),) * 3
        Search ranges of kp, ki, kd (searched in log10; lo > 0).
    duration, amplitude, overshoot_max, effort_max, noise_gain_max
        The step and its limits, as :func:`step_cost`.
    damping_min : float
        Least damping ratio of any closed-loop pole (keeps the loop from chattering at the
        Nyquist frequency, which ITAE alone does not see).
    output_limit, derivative_filter, delay : float, float, int
        The designed PID's output clamp [V], derivative filter time constant [s] (0:
        unfiltered; unless ``filter_bounds`` searches it) and computation delay [samples].
    seed, maxiter, popsize : int
        Seed (reproducible), generations and population per parameter of the global search.
    x0 : (kp, ki, kd), optional
        A starting point included in the initial population (e.g. the manifest's gains).
    filter_bounds : (lo, hi), optional
        Search the derivative filter's time constant in this range [s] (lo > 0, in log).

    Returns
    -------
    OptimisedPID
    """
    model = discretise_plant(model, sample_time)  # once, not per evaluation
    every = list(bounds) + ([filter_bounds] if filter_bounds is not None else [])
    lo = np.log10([b[0] for b in every])
    hi = np.log10([b[1] for b in every])
    spec: dict[str, Any] = {
        "duration": duration,
        "amplitude": amplitude,
        "overshoot_max": overshoot_max,
        "effort_max": effort_max,
        "damping_min": damping_min,
        "noise_gain_max": noise_gain_max,
    }
    evals = [0]

    def make(x: np.ndarray) -> PID:
        p = np.clip(10.0 ** np.asarray(x), 10.0**lo, 10.0**hi)
        tf = float(p[3]) if filter_bounds is not None else derivative_filter
        return PID(p[0], p[1], p[2], sample_time, output_limit, tf, delay)

    def cost(x: np.ndarray) -> float:
        evals[0] += 1
        return step_cost(model, make(x), **spec)

    init = _initial_population(lo, hi, popsize, seed, x0, filter_bounds)
    best = _global_then_polish(cost, lo, hi, init, maxiter, seed)
    return OptimisedPID(make(best.x), float(best.fun), evals[0])


def _initial_population(
    lo: np.ndarray,
    hi: np.ndarray,
    popsize: int,
    seed: int,
    x0: tuple[float, float, float] | None,
    filter_bounds: tuple[float, float] | None,
) -> np.ndarray:
    """The first generation in log10 space, ``x0`` (if given) its first member."""
    rng = np.random.default_rng(seed)
    init = lo + (hi - lo) * rng.random((popsize * lo.size, lo.size))
    if x0 is not None:
        start = np.array(x0, dtype=float)
        if filter_bounds is not None:  # the filter starts mid-range (geometric mean)
            start = np.append(start, math.sqrt(filter_bounds[0] * filter_bounds[1]))
        init[0] = np.clip(np.log10(np.maximum(start, 10.0**lo)), lo, hi)
    return init


def _global_then_polish(
    cost: Any, lo: np.ndarray, hi: np.ndarray, init: np.ndarray, maxiter: int, seed: int
) -> optimize.OptimizeResult:
    """Differential evolution (seeded) over the log-gains, then Nelder-Mead from its best; the
    better of the two."""
    de = optimize.differential_evolution(
        cost,
        list(zip(lo, hi, strict=True)),
        init=init,
        maxiter=maxiter,
        seed=seed,
        polish=False,
        tol=1e-6,
        updating="immediate",
    )
    nm = optimize.minimize(
        cost, de.x, method="Nelder-Mead", options={"xatol": 1e-4, "fatol": 1e-7, "maxiter": 300}
    )
    return nm if nm.fun <= de.fun else de
