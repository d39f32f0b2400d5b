"""Compiled closed loops: Eq. 19 PID and the 4-H-3 BP-PID inside numba kernels.

The readable controllers (:class:`hydrocli.control.pid.PID`,
:class:`hydrocli.control.bppid.BPPID`) stay the reference; this module runs the same
arithmetic, sample by sample, in compiled code, batched over rows (scenarios, Monte Carlo
draws):

* :func:`simulate_batch` -- the sampled linear plant (ZOH state space ``A, B, C, D``), one row
  per scenario or draw, each with its own plant, reference, noise, input disturbance and
  optional plant change part-way (the state mapped by :func:`hydrocli.control.pid.map_state`
  in Python, as the reference does);
* :func:`bench_block` -- the nonlinear plant (:mod:`hydrocli.plant.nonlinear`, RK4) behind the
  bench's simulator target, with the host interlocks evaluated per sample
  (:func:`hydrocli.daq.loop.run_loop` uses it).

The linear-plant rows run in one loop per controller type (:func:`_pid_rows`,
:func:`_bppid_rows`: the controller's signal state in locals, its settings read once), held
bit for bit to the generic loop through :func:`controller_step` (:func:`_generic_rows`).

A controller is packed into flat float arrays (:func:`pack`): settings ``cp``, signal state
``cs``, weights ``w`` and momentum ``vel`` (empty for a PID); :func:`unpack` writes a row's
final state back into the Python object.  The tests check every kernel against the reference
to 1e-12 relative on steps, noise, plant changes, saturation/anti-windup and frozen vs learning
networks; the remaining differences are the order of floating-point sums (BLAS vs loops).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from hydrocli.control.bppid import BPPID
from hydrocli.control.pid import PID, map_state
from hydrocli.plant import nonlinear as nl

__all__ = [
    "BENCH_COLUMNS",
    "BPPID_KIND",
    "PID_KIND",
    "bench_block",
    "controller_step",
    "n_state",
    "pack",
    "packed_gains",
    "simulate_batch",
    "unpack",
]

#: Controller kinds in the packed settings ``cp[0]``.
PID_KIND, BPPID_KIND = 0.0, 1.0

# settings cp
_KIND, _LIM, _ALPHA, _KP, _KI, _KD, _SCALE, _ETA, _MOM, _LEARN, _SIGN, _J, _LO, _SPAN = (
    0,
    1,
    2,
    3,
    4,
    5,
    6,
    7,
    8,
    9,
    10,
    11,
    12,
    15,
)
_HID = 18
_DELAY = 19
N_CP = 20
# signal state cs: v (unsaturated), u(k-1), u(k-2), e(k-1), d(k-1), y(k-1), cache set,
# du/dK (3), gains (3), network input p (4), outputs o (3), output held for the next sample
# (delay 1), hidden activations a1 (H)
_V, _U, _U2, _E1, _D1, _Y1, _CACHED, _DU, _G, _P, _O = 0, 1, 2, 3, 4, 5, 6, 7, 10, 13, 17
_UH, _A1 = 20, 21


def n_state(hidden: int) -> int:
    """Length of the packed signal state.

    Parameters
    ----------
    hidden : int
        Hidden-layer neurons of a BP-PID (0 for a PID).
    """
    return _A1 + hidden


# --------------------------------------------------------------------------- packing
def pack(controller: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pack a controller for the kernels.

    Parameters
    ----------
    controller : PID or BPPID
        In its current state (exactly these classes: a subclass may change ``update``).

    Returns
    -------
    cp, cs, w, vel : ndarray
        Settings, signal state, flat weights ``W1, b1, W2, b2`` and their momentum (empty
        for a PID).
    """

    if type(controller) is PID:
        cp = np.zeros(N_CP)
        cp[_KIND], cp[_LIM], cp[_ALPHA] = PID_KIND, controller.output_limit, controller.alpha
        cp[_KP], cp[_KI], cp[_KD] = controller.kp, controller.ki, controller.kd
        cs = np.zeros(n_state(0))
        v, e1, d1 = controller.state()
        lim = controller.output_limit
        cs[_V], cs[_E1], cs[_D1] = v, e1, d1
        cs[_U] = lim if v > lim else (-lim if v < -lim else v)
        cs[_G : _G + 3] = controller.gains
        cp[_DELAY], cs[_UH] = controller.delay, controller._held
        return cp, cs, np.zeros(0), np.zeros(0)
    if type(controller) is BPPID:
        return _pack_bppid(controller)
    raise TypeError(f"no compiled kernel for {type(controller).__name__}")


def _pack_bppid(c: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    h = c.hidden
    cp = np.zeros(N_CP)
    cp[_KIND], cp[_LIM], cp[_ALPHA] = BPPID_KIND, c.output_limit, c.alpha
    cp[_SCALE], cp[_ETA], cp[_MOM] = c.signal_scale, c.learning_rate, c.momentum
    cp[_LEARN] = 1.0 if c.learning else 0.0
    if c.sensitivity == "sign":
        cp[_SIGN] = 1.0
    else:
        cp[_J] = c.sensitivity
    cp[_LO : _LO + 3], cp[_SPAN : _SPAN + 3], cp[_HID] = c.lo, c.span, h
    cp[_DELAY] = c.delay
    cs = np.zeros(n_state(h))
    cs[_UH] = c._held
    cs[_V], cs[_U], cs[_U2], cs[_E1], cs[_D1] = c._v, c._u, c._u2, c._e1, c._d1
    cs[_DU : _DU + 3] = c._du_dK
    cs[_G : _G + 3] = c.gains
    if c._y1 is not None:
        cs[_Y1] = c._y1
    if c._cache is not None:
        p, _, a1, _, o = c._cache
        cs[_CACHED] = 1.0
        cs[_P : _P + 4], cs[_O : _O + 3], cs[_A1 : _A1 + h] = p, o, a1
    return cp, cs, _flat(c.weights), _flat(c.velocity)


def packed_gains(cs: np.ndarray) -> tuple[float, float, float]:
    """The gains (kp, ki, kd) a packed controller used at its last step.

    Parameters
    ----------
    cs : ndarray
        Signal state as :func:`pack` lays it out.
    """
    return float(cs[_G]), float(cs[_G + 1]), float(cs[_G + 2])


def _flat(w: dict) -> np.ndarray:
    return np.concatenate([np.ravel(w[k]) for k in ("W1", "b1", "W2", "b2")]).astype(float)


def _unflat(a: np.ndarray, h: int) -> dict[str, np.ndarray]:
    i = np.cumsum([0, 4 * h, h, 3 * h, 3])
    return {
        "W1": a[i[0] : i[1]].reshape(h, 4).copy(),
        "b1": a[i[1] : i[2]].copy(),
        "W2": a[i[2] : i[3]].reshape(3, h).copy(),
        "b2": a[i[3] : i[4]].copy(),
    }


def unpack(controller: Any, cs: np.ndarray, w: np.ndarray, vel: np.ndarray) -> None:
    """Write a packed state (one row) back into ``controller``, in place.

    Parameters
    ----------
    controller : PID or BPPID
        The controller that was packed (same settings).
    cs, w, vel : ndarray
        Signal state, weights and momentum as :func:`pack` lays them out.
    """

    if type(controller) is PID:
        controller.set_state((cs[_V], cs[_E1], cs[_D1]))
        controller._held = float(cs[_UH])
        return
    c, h = controller, controller.hidden
    c._v, c._u, c._u2, c._e1, c._d1 = (float(cs[i]) for i in (_V, _U, _U2, _E1, _D1))
    c._du_dK = cs[_DU : _DU + 3].copy()
    c._held = float(cs[_UH])
    c._gains = tuple(float(g) for g in cs[_G : _G + 3])
    if cs[_CACHED]:
        c._y1 = float(cs[_Y1])
        p, o, a1 = cs[_P : _P + 4].copy(), cs[_O : _O + 3].copy(), cs[_A1 : _A1 + h].copy()
        c._cache = (p, None, a1, None, o)  # z1, z2 are not needed by backward()
    c.weights, c.velocity = _unflat(w, h), _unflat(vel, h)


# --------------------------------------------------------------------------- controllers
@njit(cache=True, inline="always")
def _clamp(v, lim):
    return lim if v > lim else (-lim if v < -lim else v)


@njit(cache=True, inline="always")
def _delayed(cp, cs, u):
    """The output to apply now: ``u`` itself, or with a computation delay the one held."""
    if cp[_DELAY] == 0.0:
        return u
    held = cs[_UH]
    cs[_UH] = u
    return held


@njit(cache=True)
def _pid_step(cp, cs, r, y):
    e = r - y
    a = cp[_ALPHA]
    e1, d1 = cs[_E1], cs[_D1]
    d = a * d1 + (1.0 - a) * (e - e1)
    v = cs[_V] + cp[_KP] * (e - e1) + cp[_KD] * (d - d1)
    vi = v + cp[_KI] * e
    lim = cp[_LIM]
    if not ((vi > lim and e > 0.0) or (vi < -lim and e < 0.0)):
        v = vi
    u = _clamp(v, lim)
    cs[_V], cs[_E1], cs[_D1], cs[_U2], cs[_U] = v, e, d, cs[_U], u
    return _delayed(cp, cs, u)


@njit(cache=True)
def _bppid_step(cp, cs, w, vel, scratch, r, y):
    h = int(cp[_HID])
    e = r - y
    if cp[_LEARN] != 0.0 and cs[_CACHED] != 0.0 and cp[_ETA] > 0.0:
        _learn(
            cs, w, vel, scratch, e, y, h, cp[_SIGN] != 0.0, cp[_J], cp[_ETA], cp[_MOM],
            cp[_SPAN], cp[_SPAN + 1], cp[_SPAN + 2],
        )  # fmt: skip
    u = _bppid_output(
        cs, w, h, r, y, e, cp[_LIM], cp[_SCALE], cp[_ALPHA],
        cp[_LO], cp[_LO + 1], cp[_LO + 2], cp[_SPAN], cp[_SPAN + 1], cp[_SPAN + 2],
    )  # fmt: skip
    return _delayed(cp, cs, u)


@njit(cache=True)
def controller_step(cp, cs, w, vel, scratch, r, y):
    """One sample of a packed controller: its output [V], saturated (``cs``, ``w``, ``vel``
    updated in place).

    Parameters
    ----------
    cp, cs, w, vel : ndarray
        As :func:`pack`.
    scratch : ndarray
        Work space of at least ``hidden`` floats.
    r, y : float
        Reference and measurement [V].
    """
    if cp[_KIND] == PID_KIND:
        return _pid_step(cp, cs, r, y)
    return _bppid_step(cp, cs, w, vel, scratch, r, y)


# --------------------------------------------------------------------------- linear plant
@njit(cache=True, inline="always")
def _plant_output(c, dd, x, u):
    """The sampled plant's output ``y = C x + D u`` (the input held from the last sample)."""
    y = dd * u
    for i in range(x.size):
        y += c[i] * x[i]
    return y


@njit(cache=True, inline="always")
def _plant_step(a, b, x, xn, u):
    """One sample of the sampled plant, ``x <- A x + B u`` in place (``xn``: work space)."""
    n = x.size
    for i in range(n):
        s = b[i] * u
        for j in range(n):
            s += a[i, j] * x[j]
        xn[i] = s
    x[:] = xn


@njit(cache=True)
def _pid_rows(A, B, C, D, X, R, NOISE, DIST, k0, k1, rows, cp, CS, Y, U, E, G):
    """:func:`_linear_rows` of a PID: :func:`_pid_step`'s arithmetic with its state in locals.

    The same operations in the same order (so the same numbers, tested against
    :func:`_linear_rows`), ~2x faster: the signal state stays in registers, not in ``cs``.
    """
    xn = np.empty(X.shape[1])
    al, kp, ki, kd, lim = cp[_ALPHA], cp[_KP], cp[_KI], cp[_KD], cp[_LIM]
    delayed = cp[_DELAY] != 0.0
    for m in rows:
        x, cs = X[m], CS[m]
        a, b, c, dd = A[m], B[m], C[m], D[m]
        if k0[m] > 0:  # continuing after a plant change: the output applied last
            u_held = U[m, k0[m] - 1]
        else:
            u_held = 0.0 if delayed else cs[_U]
        v, e1, d1, u1, u2, held = cs[_V], cs[_E1], cs[_D1], cs[_U], cs[_U2], cs[_UH]
        g0, g1, g2 = cs[_G], cs[_G + 1], cs[_G + 2]
        for k in range(k0[m], k1[m]):
            y = _plant_output(c, dd, x, u_held)
            ym = y + NOISE[m, k]
            e = R[m, k] - ym
            d = al * d1 + (1.0 - al) * (e - e1)
            vv = v + kp * (e - e1) + kd * (d - d1)
            vi = vv + ki * e
            if not ((vi > lim and e > 0.0) or (vi < -lim and e < 0.0)):
                vv = vi
            uc = _clamp(vv, lim)
            v, e1, d1, u2, u1 = vv, e, d, u1, uc
            if delayed:  # _delayed: apply the output held from the last sample
                u, held = held, uc
            else:
                u = uc
            uin = u + DIST[m, k]
            _plant_step(a, b, x, xn, uin)
            Y[m, k], U[m, k], E[m, k] = y, u, e
            G[m, k, 0], G[m, k, 1], G[m, k, 2] = g0, g1, g2
            u_held = u
        cs[_V], cs[_E1], cs[_D1], cs[_U2], cs[_U], cs[_UH] = v, e1, d1, u2, u1, held


@njit(cache=True, inline="always")
def _learn(cs, w, vel, d1, e, y, h, sign, Jc, eta, mom, span0, span1, span2):
    """The BP-PID's backward pass and momentum update from the last sample's cache (the
    settings passed in, so that a sample loop reads them once)."""
    if sign:
        prod = (y - cs[_Y1]) * (cs[_U] - cs[_U2])
        J = 1.0 if prod > 0.0 else (-1.0 if prod < 0.0 else (0.0 if prod == 0.0 else prod))
    else:
        J = Jc
    if J == 0.0:
        return
    c = -e * J
    iw2, ib2 = 5 * h, 8 * h
    d2_0 = c * cs[_DU] * span0 * cs[_O] * (1.0 - cs[_O])
    d2_1 = c * cs[_DU + 1] * span1 * cs[_O + 1] * (1.0 - cs[_O + 1])
    d2_2 = c * cs[_DU + 2] * span2 * cs[_O + 2] * (1.0 - cs[_O + 2])
    for i in range(h):
        a = cs[_A1 + i]
        s = w[iw2 + i] * d2_0 + w[iw2 + h + i] * d2_1 + w[iw2 + 2 * h + i] * d2_2
        d1[i] = s * (1.0 - a * a)
    p0, p1, p2, p3 = cs[_P], cs[_P + 1], cs[_P + 2], cs[_P + 3]
    for i in range(h):
        k = 4 * i
        di = d1[i]
        vel[k] = vel[k] * mom - eta * (di * p0)
        w[k] += vel[k]
        vel[k + 1] = vel[k + 1] * mom - eta * (di * p1)
        w[k + 1] += vel[k + 1]
        vel[k + 2] = vel[k + 2] * mom - eta * (di * p2)
        w[k + 2] += vel[k + 2]
        vel[k + 3] = vel[k + 3] * mom - eta * (di * p3)
        w[k + 3] += vel[k + 3]
        k = 4 * h + i
        vel[k] = vel[k] * mom - eta * di
        w[k] += vel[k]
    for m in range(3):
        d2 = d2_0 if m == 0 else (d2_1 if m == 1 else d2_2)
        for i in range(h):
            k = iw2 + m * h + i
            vel[k] = vel[k] * mom - eta * (d2 * cs[_A1 + i])
            w[k] += vel[k]
        k = ib2 + m
        vel[k] = vel[k] * mom - eta * d2
        w[k] += vel[k]


@njit(cache=True, inline="always")
def _bppid_output(cs, w, h, r, y, e, lim, scale, al, lo0, lo1, lo2, sp0, sp1, sp2):
    """The network's forward pass and the incremental PID law at its gains (Eq. 19): the
    output before any computation delay [V]; the signal state and the cache that the next
    sample's :func:`_learn` reads are updated in ``cs``."""
    p0, p1, p2, p3 = r / scale, y / scale, e / scale, cs[_U] / lim
    for i in range(h):
        z = w[4 * i] * p0 + w[4 * i + 1] * p1 + w[4 * i + 2] * p2 + w[4 * i + 3] * p3
        cs[_A1 + i] = math.tanh(z + w[4 * h + i])
    iw2 = 5 * h
    for m in range(3):
        z = 0.0
        for i in range(h):
            z += w[iw2 + m * h + i] * cs[_A1 + i]
        cs[_O + m] = 1.0 / (1.0 + math.exp(-(z + w[8 * h + m])))
    kp = lo0 + sp0 * cs[_O]
    ki = lo1 + sp1 * cs[_O + 1]
    kd = lo2 + sp2 * cs[_O + 2]
    e1, d1 = cs[_E1], cs[_D1]
    d = al * d1 + (1.0 - al) * (e - e1)
    du0, du2 = e - e1, d - d1
    v = cs[_V] + kp * du0 + kd * du2
    vi = v + ki * e
    if not ((vi > lim and e > 0.0) or (vi < -lim and e < 0.0)):
        v = vi
    if abs(v) >= lim:
        u = math.copysign(lim, v)
        cs[_DU], cs[_DU + 1], cs[_DU + 2] = 0.0, 0.0, 0.0
    else:
        u = v
        cs[_DU], cs[_DU + 1], cs[_DU + 2] = du0, e, du2
    cs[_P], cs[_P + 1], cs[_P + 2], cs[_P + 3] = p0, p1, p2, p3
    cs[_CACHED] = 1.0
    cs[_V], cs[_U2], cs[_U] = v, cs[_U], u
    cs[_E1], cs[_D1], cs[_Y1] = e, d, y
    cs[_G], cs[_G + 1], cs[_G + 2] = kp, ki, kd
    return u


@njit(cache=True)
def _bppid_rows(A, B, C, D, X, R, NOISE, DIST, k0, k1, rows, cp, CS, W, VEL, Y, U, E, G):
    """:func:`_linear_rows` of a BP-PID: :func:`_bppid_step`'s :func:`_learn` and
    :func:`_bppid_output` with the settings read once (the same numbers, tested against the
    per-sample :func:`_generic_rows`; ~1.5x faster)."""
    xn = np.empty(X.shape[1])
    h = int(cp[_HID])
    scratch = np.empty(max(1, h))
    lim, scale, al = cp[_LIM], cp[_SCALE], cp[_ALPHA]
    learning = cp[_LEARN] != 0.0 and cp[_ETA] > 0.0
    sign = cp[_SIGN] != 0.0
    Jc, eta, mom = cp[_J], cp[_ETA], cp[_MOM]
    lo0, lo1, lo2 = cp[_LO], cp[_LO + 1], cp[_LO + 2]
    sp0, sp1, sp2 = cp[_SPAN], cp[_SPAN + 1], cp[_SPAN + 2]
    delayed = cp[_DELAY] != 0.0
    for m in rows:
        x, cs, w, vel = X[m], CS[m], W[m], VEL[m]
        a, b, c, dd = A[m], B[m], C[m], D[m]
        if k0[m] > 0:
            u_held = U[m, k0[m] - 1]
        else:
            u_held = 0.0 if delayed else cs[_U]
        for k in range(k0[m], k1[m]):
            y = _plant_output(c, dd, x, u_held)
            ym = y + NOISE[m, k]
            r = R[m, k]
            e = r - ym
            if learning and cs[_CACHED] != 0.0:
                _learn(cs, w, vel, scratch, e, ym, h, sign, Jc, eta, mom, sp0, sp1, sp2)
            uc = _bppid_output(
                cs, w, h, r, ym, e, lim, scale, al, lo0, lo1, lo2, sp0, sp1, sp2
            )  # fmt: skip
            if delayed:
                u = cs[_UH]
                cs[_UH] = uc
            else:
                u = uc
            uin = u + DIST[m, k]
            _plant_step(a, b, x, xn, uin)
            Y[m, k], U[m, k], E[m, k] = y, u, e
            G[m, k, 0], G[m, k, 1], G[m, k, 2] = cs[_G], cs[_G + 1], cs[_G + 2]
            u_held = u


@njit(cache=True)
def _linear_rows(A, B, C, D, X, R, NOISE, DIST, k0, k1, rows, cp, CS, W, VEL, Y, U, E, G):
    if cp[_KIND] == PID_KIND:
        _pid_rows(A, B, C, D, X, R, NOISE, DIST, k0, k1, rows, cp, CS, Y, U, E, G)
    else:
        _bppid_rows(A, B, C, D, X, R, NOISE, DIST, k0, k1, rows, cp, CS, W, VEL, Y, U, E, G)


@njit(cache=True)
def _generic_rows(A, B, C, D, X, R, NOISE, DIST, k0, k1, rows, cp, CS, W, VEL, Y, U, E, G):
    """The rows sample by sample through :func:`controller_step` (what :func:`_pid_rows` and
    :func:`_bppid_rows` specialise; the tests hold them to it bit for bit)."""
    xn = np.empty(X.shape[1])
    scratch = np.empty(max(1, int(cp[_HID])))
    for m in rows:
        x, cs, w, vel = X[m], CS[m], W[m], VEL[m]
        a, b, c, dd = A[m], B[m], C[m], D[m]
        if k0[m] > 0:  # continuing after a plant change: the output applied last
            u_held = U[m, k0[m] - 1]
        else:
            u_held = 0.0 if cp[_DELAY] != 0.0 else cs[_U]
        for k in range(k0[m], k1[m]):
            y = _plant_output(c, dd, x, u_held)
            ym = y + NOISE[m, k]
            u = controller_step(cp, cs, w, vel, scratch, R[m, k], ym)
            uin = u + DIST[m, k]
            _plant_step(a, b, x, xn, uin)
            Y[m, k], U[m, k], E[m, k] = y, u, R[m, k] - ym
            G[m, k, 0], G[m, k, 1], G[m, k, 2] = cs[_G], cs[_G + 1], cs[_G + 2]
            u_held = u


def _stack(plants: list[tuple]) -> tuple[np.ndarray, ...]:
    sizes = {p[0].shape[0] for p in plants}
    if len(sizes) != 1:
        raise ValueError(f"plants of a batch must have one state size, got {sorted(sizes)}")
    return (
        np.ascontiguousarray([p[0] for p in plants], dtype=float),
        np.ascontiguousarray([p[1] for p in plants], dtype=float),
        np.ascontiguousarray([p[2] for p in plants], dtype=float),
        np.array([float(p[3]) for p in plants]),
    )


def _rows(a: np.ndarray | None, shape: tuple[int, int]) -> np.ndarray:
    if a is None:
        return np.zeros(shape)
    return np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=float), shape))


def simulate_batch(
    plants: list[tuple],
    controller: Any,
    r: np.ndarray,
    noise: np.ndarray | None = None,
    disturbance: np.ndarray | None = None,
    changes: list[tuple[int, tuple] | None] | None = None,
    state: tuple[np.ndarray, ...] | None = None,
) -> dict[str, Any]:
    """Closed loops of one controller around a batch of ZOH-sampled linear plants.

    Every row starts from ``controller``'s current state (call ``reset()`` first for rest),
    so a BP-PID starts each row from the same weights and learns on its own.

    Parameters
    ----------
    plants : list of (A, B, C, D)
        One discretised plant per row (:func:`hydrocli.control.pid.discretise_plant`), all of one
        state size.
    controller : PID or BPPID
    r : ndarray
        ``(rows, samples)`` reference [V] (or ``(samples,)``, the same for every row).
    noise, disturbance : ndarray, optional
        Measurement noise and input disturbance [V], shaped like ``r`` (default zero).
    changes : list of (sample, plant) or None, optional
        Per row: switch to ``plant`` at that sample (state mapped by ``map_state``).
    state : tuple, optional
        Packed ``(cs, w, vel)`` per row to start from, instead of ``controller``'s.

    Returns
    -------
    dict
        ``y, u, e`` ``(rows, samples)``, ``gains`` ``(rows, samples, 3)`` as
        :func:`~hydrocli.control.closed_loop.simulate_loop`, and ``state``: the packed
        ``(cs, w, vel)`` rows at the end (for :func:`unpack`).
    """

    rows = len(plants)
    n = np.shape(r)[-1]
    R = _rows(r, (rows, n))
    NOISE, DIST = _rows(noise, (rows, n)), _rows(disturbance, (rows, n))
    cp, cs, w, vel = pack(controller)
    if state is None:
        CS, W, VEL = (np.tile(a, (rows, 1)) for a in (cs, w, vel))
    else:
        CS, W, VEL = (np.ascontiguousarray(a, dtype=float).copy() for a in state)
    A, B, C, D = _stack(plants)
    X = np.zeros((rows, A.shape[1]))
    Y, U, E = np.zeros((rows, n)), np.zeros((rows, n)), np.zeros((rows, n))
    G = np.zeros((rows, n, 3))
    changes = changes or [None] * rows
    k_sw = np.array([n if ch is None or not 0 < ch[0] < n else int(ch[0]) for ch in changes])
    every = np.arange(rows)
    args = (cp, CS, W, VEL, Y, U, E, G)
    _linear_rows(A, B, C, D, X, R, NOISE, DIST, np.zeros(rows, np.int64), k_sw, every, *args)
    switched = np.flatnonzero(k_sw < n)
    if switched.size:
        new = [ch[1] for m in switched if (ch := changes[m]) is not None]
        A2, B2, C2, D2 = _stack(new)
        X2 = np.array([map_state(X[m], plants[m], p) for m, p in zip(switched, new, strict=True)])
        idx = np.arange(switched.size)
        sub = (CS[switched], W[switched], VEL[switched])
        Ys, Us, Es, Gs = Y[switched], U[switched], E[switched], G[switched]
        _linear_rows(
            A2, B2, C2, D2, X2, R[switched], NOISE[switched], DIST[switched],
            k_sw[switched], np.full(switched.size, n), idx, cp, *sub, Ys, Us, Es, Gs,
        )  # fmt: skip
        Y[switched], U[switched], E[switched], G[switched] = Ys, Us, Es, Gs
        CS[switched], W[switched], VEL[switched] = sub
    return {"y": Y, "u": U, "e": E, "gains": G, "state": (CS, W, VEL)}


# --------------------------------------------------------------------------- bench
#: Row layout of :func:`bench_block` (the columns of hydrocli.daq.loop.COLUMNS without the
#: host-timing ones).
BENCH_COLUMNS = (
    "t",
    "seq",
    "cmd_seq",
    "command",
    "force",
    "error",
    "valve",
    "valve_applied",
    "kp",
    "ki",
    "kd",
    "p1",
    "p2",
    "p_s",
    "overrun",
)


@njit(cache=True, inline="always")
def _record(row, k, period, cmd_seq, r, f, u, applied, cs, p1, p2, ps):
    """One row of :data:`BENCH_COLUMNS` (``overrun``: the host's command was not the one
    answering the previous sample)."""
    row[0], row[1], row[2], row[3], row[4], row[5] = k * period, k, cmd_seq, r, f, r - f
    row[6], row[7], row[8], row[9], row[10] = u, applied, cs[_G], cs[_G + 1], cs[_G + 2]
    row[11], row[12], row[13] = p1, p2, ps
    row[14] = 1.0 if (k > 0 and cmd_seq != k - 1) else 0.0


@njit(cache=True)
def bench_block(
    s, par, h, n_sub, period, sim, command, noise, K_fF, lock, cp, cs, w, vel, rec, k0, k1
):
    """Samples ``k0..k1-1`` of a bench run on the simulator target, compiled.

    Same arithmetic as ``SimulatorTarget.read/write_valve`` around ``controller.update`` in
    ``hydrocli.daq.loop``; a sample the interlocks reject is recorded (valve 0 V, controller
    not run) and ends the block.

    Parameters
    ----------
    s, par : ndarray
        Plant state (updated in place), packed parameters (:func:`hydrocli.plant.nonlinear.pack`).
    h, n_sub, period : float, int, float
        Integrator step [s], integrator steps per sample, sample period [s].
    sim : ndarray
        ``[u_applied, cmd_seq, last_force, stuck]``, updated in place.
    command, noise : ndarray
        The whole force profile [N]; ``(k1 - k0, 4)`` noise on force, p1, p2, p_s.
    K_fF : float
        Sensor gain [V/N].
    lock : ndarray
        ``[force_limit, pressure_limit, force_range, stuck_samples, stuck_error,
        valve_limit]``.
    cp, cs, w, vel : ndarray
        The packed controller (:func:`pack`), updated in place.
    rec : ndarray
        ``(k1 - k0, len(BENCH_COLUMNS))`` rows to fill.
    k0, k1 : int
        Sample range.

    Returns
    -------
    int
        Rows written (fewer than ``k1 - k0`` when the last one tripped).
    """
    k1_ = np.empty(nl._NSTATE)
    k2_ = np.empty(nl._NSTATE)
    k3_ = np.empty(nl._NSTATE)
    k4_ = np.empty(nl._NSTATE)
    tmp = np.empty(nl._NSTATE)
    scratch = np.empty(max(1, int(cp[_HID])))
    n = command.size
    ap = par[nl._AP]
    for k in range(k0, k1):
        if k > 0:
            nl._rk4(s, nl.opening_command(sim[0], par), par, h, n_sub, k1_, k2_, k3_, k4_, tmp)
        j = k - k0
        f = ap * (s[1] - s[2]) + noise[j, 0]
        p1, p2, ps = s[1] + noise[j, 1], s[2] + noise[j, 2], s[5] + noise[j, 3]
        r = command[min(k, n - 1)]
        # The interlocks (those of hydrocli.daq.loop) stay in the loop body: as a helper, even
        # inline="always", they cost 3 % per sample (0.570 -> 0.589 us CPU, bench_block alone,
        # PID at 1 kHz, 200k samples, best of 7, three alternated runs).
        if f == sim[2] and abs(r - f) > lock[4]:  # the force frozen, the error large
            sim[3] += 1.0
        else:
            sim[3] = 0.0
        trip = not (
            math.isfinite(f) and math.isfinite(p1) and math.isfinite(p2) and math.isfinite(ps)
        )
        trip = trip or abs(f) > lock[0]
        for p in (p1, p2, ps):
            trip = trip or p > lock[1] or p < -1e6
        trip = trip or abs(f) > 1.2 * lock[2] or sim[3] >= lock[3]
        applied, cmd_seq = sim[0], sim[1]
        sim[1] = -1.0  # until the host answers this sample
        if trip:
            u = 0.0
        else:
            u = controller_step(cp, cs, w, vel, scratch, r * K_fF, f * K_fF)
            sim[0] = min(max(u, -lock[5]), lock[5])
            sim[1] = k
        _record(rec[j], k, period, cmd_seq, r, f, u, applied, cs, p1, p2, ps)
        sim[2] = f
        if trip:
            return j + 1
    return k1 - k0
