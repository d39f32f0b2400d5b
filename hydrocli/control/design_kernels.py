"""Compiled step metrics for the design loops: the Monte Carlo draws and the optimiser.

:func:`hydrocli.control.metrics.step_metrics` stays the readable reference; this module runs
the same arithmetic in numba, batched over rows (the Monte Carlo draws of one controller):

* :func:`step_metrics_rows` -- every :class:`~hydrocli.control.metrics.StepMetrics` field of
  each row's step response, from ``t[0]``, with the reference given per sample.  The
  integrals and the final-value mean sum their terms in numpy's pairwise order
  (:func:`_pairwise_sum`, as ``np.add.reduce`` does on a contiguous array), so the numbers are
  those of the reference bit for bit (tested), not merely close;
* :func:`pid_step_metrics`, :func:`pid_cost_terms` -- a PID's closed-loop step response (the
  loop of :func:`hydrocli.control.kernels.simulate_batch`), its metrics and the loop's state
  matrix (:func:`hydrocli.control.design.closed_loop_matrix`, element by element): what the
  optimiser's cost (:func:`hydrocli.control.design.step_cost`) needs, bit for bit, without
  the Python around it;
* :func:`gramian`, :func:`noise_gain_estimate` -- the doubling sum and the noise gain of
  :func:`hydrocli.control.design.noise_gain` in compiled loops.  Their sums run in another
  order than BLAS (about 1e-15 relative apart, tested to 1e-12), so the cost uses them only
  to see that a gain lies clearly inside its limit, where the penalty is zero whatever the
  last bits;
* :func:`grid_margins_many` -- the Monte Carlo's gain and phase margins
  (:func:`hydrocli.control.design.margins_on_grid_many`): the plants' frequency responses by
  Gaussian elimination and the crossings, agreeing with the numpy reference to about 1e-15
  relative (tested to 1e-12), not bit for bit.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from hydrocli.control.kernels import _ALPHA, _DELAY, _KD, _KI, _KP, _linear_rows, pack
from hydrocli.control.metrics import StepMetrics, _tail_len

__all__ = [
    "FIELDS",
    "as_step_metrics",
    "gramian",
    "grid_margins_many",
    "noise_gain_estimate",
    "pid_cost_terms",
    "pid_step_metrics",
    "step_metrics_rows",
]

#: Columns of :func:`step_metrics_rows`: the fields of StepMetrics, in their order.
FIELDS = (
    "rise_time",
    "settling_time_2",
    "settling_time_5",
    "overshoot",
    "peak",
    "peak_time",
    "steady_state_error",
    "iae",
    "itae",
    "control_effort",
    "settled",
    "y0",
    "yf",
    "control_peak",
)
#: numpy's pairwise-summation block (``PW_BLOCKSIZE`` in its loops_utils.h)
_BLOCK = 128


@njit(cache=True)
def _block_sum(a, lo, n):
    """``sum(a[lo:lo + n])`` for ``n <= 128`` as numpy sums a block: 8 partial sums."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def _pairwise_sum(a, lo, n):
    """``sum(a[lo:lo + n])`` in numpy's pairwise order (``np.add.reduce``, contiguous).

    numpy halves a range (the first half a multiple of 8 long) until it is at most 128 long
    and adds the halves' sums; this walks the same tree with an explicit stack (numba's
    cache does not take recursive functions).
    """
    task_lo = np.empty(128, np.int64)  # pending: a range (n > 0) or "add the top two" (n < 0)
    task_n = np.empty(128, np.int64)
    value = np.empty(64)
    nt, nv = 1, 0
    task_lo[0], task_n[0] = lo, n
    while nt:
        nt -= 1
        tl, tn = task_lo[nt], task_n[nt]
        if tn < 0:
            nv -= 1
            value[nv - 1] = value[nv - 1] + value[nv]
        elif tn <= _BLOCK:
            value[nv] = _block_sum(a, tl, tn)
            nv += 1
        else:
            n2 = tn // 2
            n2 -= n2 % 8
            task_lo[nt], task_n[nt] = 0, -1  # after both halves: left + right
            task_lo[nt + 1], task_n[nt + 1] = tl + n2, tn - n2
            task_lo[nt + 2], task_n[nt + 2] = tl, n2  # the left half first
            nt += 3
    return value[0]


@njit(cache=True)
def _trapezoid(f, ts, work):
    """``np.trapezoid(f, ts)``: the same terms, summed in the same order."""
    n = f.size
    for i in range(n - 1):
        work[i] = (ts[i + 1] - ts[i]) * (f[i + 1] + f[i]) / 2.0
    return _pairwise_sum(work, 0, n - 1)


@njit(cache=True)
def _nanmax(a):
    """``np.max(a)``: NaN if any element is NaN."""
    m = a[0]
    for i in range(1, a.size):
        if not math.isnan(m) and (a[i] > m or math.isnan(a[i])):
            m = a[i]
    return m


@njit(cache=True)
def _settling(ts, z, threshold, tail):
    """Settling time into ``|z - 1| < threshold`` (NaN unless it holds for the tail)."""
    n = z.size
    first_in = 0
    for i in range(n - 1, -1, -1):
        if abs(z[i] - 1.0) >= threshold:
            first_in = i + 1
            break
    if first_in >= n - tail + 1:
        return math.nan, False
    return ts[first_in], True


@njit(cache=True)
def _row_metrics(ts, y, r, u, tail, out, work, z):
    n = y.size
    y_end = _pairwise_sum(y, n - tail, tail) / tail
    ref = r[n - 1]
    y0 = y[0]
    for i in range(n):
        z[i] = abs(r[i] - y[i])
    iae = _trapezoid(z, ts, work)
    for i in range(n):
        z[i] = ts[i] * abs(r[i] - y[i])
    itae = _trapezoid(z, ts, work)
    for i in range(n):
        z[i] = abs(u[i])
    upeak = _nanmax(z)
    effort = _trapezoid(z, ts, work)
    step = ref - y0
    out[6], out[7], out[8], out[9] = ref - y_end, iae, itae, effort
    out[11], out[12], out[13] = y0, ref, upeak
    if step == 0.0 or not math.isfinite(step):
        out[0], out[1], out[2], out[3] = math.nan, math.nan, math.nan, math.nan
        out[4], out[5], out[10] = y0, 0.0, 0.0
        return
    sgn = math.copysign(1.0, step)
    for i in range(n):
        z[i] = sgn * (y[i] - y0) / abs(step)
    lo, hi = -1, -1
    for i in range(n):  # as control.step_info finds them (the reference asks it)
        if lo < 0 and sgn * ((y[i] - y0) - 0.1 * step) >= 0.0:
            lo = i
        if hi < 0 and sgn * ((y[i] - y0) - 0.9 * step) >= 0.0:
            hi = i
    zmax = _nanmax(z)
    ipk, dpk = 0, abs(y[0] - y0)
    for i in range(1, n):  # np.argmax: the first maximum, or the first NaN
        d = abs(y[i] - y0)
        if not math.isnan(dpk) and (d > dpk or math.isnan(d)):
            ipk, dpk = i, d
    out[0] = math.nan if lo < 0 or hi < 0 else ts[hi] - ts[lo]
    out[1], ok2 = _settling(ts, z, 0.02, tail)
    out[2], _ = _settling(ts, z, 0.05, tail)
    x = zmax - 1.0
    out[3] = (x if x > 0.0 else 0.0) * 100.0
    out[4], out[5], out[10] = y[ipk], ts[ipk], 1.0 if ok2 else 0.0


@njit(cache=True)
def _metrics_rows(t, Y, R, U, tail, out):
    rows, n = Y.shape
    ts = np.empty(n)
    for i in range(n):
        ts[i] = t[i] - t[0]
    work, z = np.empty(n), np.empty(n)
    for m in range(rows):
        _row_metrics(ts, Y[m], R[m], U[m], tail, out[m], work, z)


def step_metrics_rows(t: np.ndarray, Y: np.ndarray, r: np.ndarray, U: np.ndarray) -> np.ndarray:
    """:func:`~hydrocli.control.metrics.step_metrics` of many step responses ``Y`` (rows),
    compiled: ``(rows, len(FIELDS))``, ``settled`` as 1.0 / 0.0.

    The same numbers as ``step_metrics(t, Y[i], r=r, u=U[i])`` per row, bit for bit, the step
    applied at ``t[0]``; ``r`` is shared by every row or given per row.
    """
    Y = np.ascontiguousarray(Y, dtype=float)
    rows, n = Y.shape
    if n < 2 or np.shape(t) != (n,):
        raise ValueError("t and the rows of Y must be 1-D of one length (at least 2 samples)")
    R = np.ascontiguousarray(np.broadcast_to(np.asarray(r, dtype=float), (rows, n)))
    out = np.empty((rows, len(FIELDS)))
    _metrics_rows(
        np.ascontiguousarray(t, dtype=float), Y, R, np.ascontiguousarray(U, dtype=float),
        _tail_len(n), out,
    )  # fmt: skip
    return out


def as_step_metrics(row: np.ndarray) -> StepMetrics:
    """One row of :func:`step_metrics_rows` as a :class:`StepMetrics`."""
    values = {k: float(v) for k, v in zip(FIELDS, row, strict=True)}
    values["settled"] = bool(values["settled"])  # type: ignore[assignment]
    return StepMetrics(**values)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- optimiser
def _loop_step_metrics(args: tuple, out: np.ndarray) -> bool:
    """One closed-loop step response (the kernel of ``simulate_batch``) and its metrics.

    The loop is called from Python, not compiled into this module's functions: numba's
    cache keys each function on its own file, so a compiled-in copy of
    :mod:`hydrocli.control.kernels` would go stale when that file changes.
    """
    A, B, C, D, cp, cs, r, t, tail = args
    n = r.size
    Y, U, zeros = np.zeros((1, n)), np.zeros((1, n)), np.zeros((1, n))
    none = np.zeros((1, 0))
    _linear_rows(
        A, B, C, D, np.zeros((1, A.shape[1])), r.reshape(1, n), zeros, zeros,
        np.zeros(1, np.int64), np.full(1, n, np.int64), np.zeros(1, np.int64), cp,
        cs.reshape(1, cs.size).copy(), none, none.copy(), Y, U, np.zeros((1, n)),
        np.zeros((1, n, 3)),
    )  # fmt: skip
    return _finite_metrics(t, Y[0], r, U[0], tail, out)


@njit(cache=True)
def _finite_metrics(t, y, r, u, tail, out):
    """:func:`_row_metrics` of a finite response (False, nothing written, if it is not)."""
    n = y.size
    for k in range(n):
        if not math.isfinite(y[k]):
            return False
    _row_metrics(t, y, r, u, tail, out, np.empty(n), np.empty(n))
    return True


@njit(cache=True)
def _closed_loop_matrix(A, B, C, kp, ki, kd, a, delay, M):
    """:func:`hydrocli.control.design.closed_loop_matrix` into ``M``: its elementwise
    operations, one by one (the same numbers)."""
    n = A.shape[0]
    m = n + 3 + delay
    ce, ce1, cd1 = kp + ki + kd * (1 - a), -(kp + kd * (1 - a)), -kd * (1 - a)
    u_row, e_row = np.zeros(m), np.zeros(m)
    for j in range(n):
        u_row[j], e_row[j] = -ce * C[j], -C[j]
    u_row[n], u_row[n + 1], u_row[n + 2] = 1.0, ce1, cd1
    M[:, :] = 0.0
    for j in range(m):  # a e_(n+2) + (1 - a) (e_row - e_(n+1))
        M[n + 2, j] = a * (1.0 if j == n + 2 else 0.0) + (1 - a) * (
            e_row[j] - (1.0 if j == n + 1 else 0.0)
        )
    for i in range(n):
        for j in range(n):
            M[i, j] = A[i, j]
    if delay:
        for i in range(n):
            M[i, n + 3] = B[i]
        M[n + 3, :] = u_row
    else:
        for i in range(n):
            for j in range(m):
                M[i, j] = M[i, j] + B[i] * u_row[j]
    M[n, :] = u_row
    M[n + 1, :] = e_row


def _cost_terms(args: tuple, M: np.ndarray, out: np.ndarray) -> bool:
    A, B, C, _, cp = args[:5]
    _closed_loop_matrix(A[0], B[0], C[0], cp[_KP], cp[_KI], cp[_KD], cp[_ALPHA], int(cp[_DELAY]), M)
    return _loop_step_metrics(args, out)


def pid_cost_terms(
    plant: tuple, pid: Any, amplitude: float, duration: float
) -> tuple[np.ndarray, StepMetrics | None]:
    """A PID's closed-loop state matrix and its step metrics (None when not finite), in one
    compiled call.

    :func:`hydrocli.control.design.closed_loop_matrix` and :func:`pid_step_metrics`, bit for
    bit: what :func:`hydrocli.control.design.step_cost` needs per evaluation besides the
    eigenvalues.
    """
    args, n_state = _step_args(plant, pid, amplitude, duration)
    M = np.empty((n_state + 3 + pid.delay,) * 2)
    out = np.empty(len(FIELDS))
    ok = _cost_terms(args, M, out)
    return M, (as_step_metrics(out) if ok else None)


def _step_args(plant: tuple, pid: Any, amplitude: float, duration: float) -> tuple:
    """The compiled step response's arguments (the plant as a batch of one, the packed PID
    from rest, reference, times, tail) and the plant's state size."""

    ts = pid.sample_time
    n = int(round(duration / ts)) + 1
    A, B, C, D = plant
    c = pid.copy() if hasattr(pid, "copy") else pid
    c.reset()
    cp, cs, _, _ = pack(c)
    A = np.ascontiguousarray(A, dtype=float)
    args = (
        A[None], np.ascontiguousarray(B, dtype=float)[None],
        np.ascontiguousarray(C, dtype=float)[None], np.array([float(D)]), cp, cs,
        np.full(n, float(amplitude)), np.arange(n) * ts, _tail_len(n),
    )  # fmt: skip
    return args, A.shape[0]


def pid_step_metrics(
    plant: tuple, pid: Any, amplitude: float, duration: float
) -> StepMetrics | None:
    """Metrics of a PID's closed-loop step response from rest, compiled (None when not finite).

    The numbers of ``step_metrics`` on :func:`~hydrocli.control.closed_loop.step_response`, bit
    for bit, without the Python around them: the optimiser's cost evaluates it thousands of
    times.
    """
    args, _ = _step_args(plant, pid, amplitude, duration)
    out = np.empty(len(FIELDS))
    ok = _loop_step_metrics(args, out)
    return as_step_metrics(out) if ok else None


@njit(cache=True)
def _matmul(X, Y, out):
    n, m, p = X.shape[0], X.shape[1], Y.shape[1]
    for i in range(n):
        for j in range(p):
            s = 0.0
            for k in range(m):
                s += X[i, k] * Y[k, j]
            out[i, j] = s


@njit(cache=True)
def gramian(M, Q, iterations=40):
    """``sum_k M^k Q M'^k`` by doubling, as :func:`hydrocli.control.design._gramian`.

    The same iteration and stopping rule in compiled loops; its sums run in another order than
    BLAS (equal to about 1e-15 relative, not bit for bit).
    """
    n = M.shape[0]
    W, P = Q.copy(), M.copy()
    T, S = np.empty((n, n)), np.empty((n, n))
    for _ in range(iterations):
        _matmul(P, W, T)
        _matmul(T, P.T, S)
        W += S
        _matmul(P, P, T)
        P[:, :] = T
        big = 0.0
        for i in range(n):
            for j in range(n):
                big = max(big, abs(P[i, j]))
        if big < 1e-17:  # also when P is all zero
            break
    return W


# --------------------------------------------------------------------------- margins
@njit(cache=True)
def _plant_response(A, B, C, D, z, h, M):
    """``h[w] = C (z_w I - A)^-1 B + D``: Gaussian elimination with partial pivoting."""
    n = A.shape[0]
    for w in range(z.size):
        for i in range(n):
            for j in range(n):
                M[i, j] = -A[i, j]
            M[i, i] += z[w]
            M[i, n] = B[i]
        for k in range(n):
            p, best = k, abs(M[k, k].real) + abs(M[k, k].imag)
            for i in range(k + 1, n):
                size = abs(M[i, k].real) + abs(M[i, k].imag)
                if size > best:
                    p, best = i, size
            if p != k:
                for j in range(k, n + 1):
                    M[k, j], M[p, j] = M[p, j], M[k, j]
            inv = 1.0 / M[k, k]
            for i in range(k + 1, n):
                f = M[i, k] * inv
                for j in range(k + 1, n + 1):
                    M[i, j] -= f * M[k, j]
        s = D + 0j
        for i in range(n - 1, -1, -1):
            g = M[i, n]
            for j in range(i + 1, n):
                g -= M[i, j] * M[j, n]
            M[i, n] = g / M[i, i]
            s += C[i] * M[i, n]
        h[w] = s


@njit(cache=True)
def _pymod(a, b):
    """Python's (and numpy's) float ``a % b``: the sign of ``b``."""
    m = np.fmod(a, b)
    if m != 0.0 and (b < 0.0) != (m < 0.0):
        m += b
    return m


@njit(cache=True)
def _unwrap(ph):
    """``np.unwrap`` of a phase in place (jumps beyond pi corrected by whole turns)."""
    n = ph.size
    correction = 0.0
    prev = ph[0]
    for i in range(1, n):
        dd = ph[i] - prev
        prev = ph[i]
        ddmod = _pymod(dd + math.pi, 2.0 * math.pi) - math.pi
        if ddmod == -math.pi and dd > 0.0:
            ddmod = math.pi
        if abs(dd) >= math.pi:
            correction += ddmod - dd
        ph[i] += correction


@njit(cache=True)
def _margins(L, mag, ph):
    """Gain [dB] and phase margin [deg] of ``L`` on a rising grid, as ``_grid_margins``."""
    n = L.size
    for i in range(n):
        mag[i] = abs(L[i])
        ph[i] = math.atan2(L[i].imag, L[i].real)
    _unwrap(ph)
    pm = math.inf
    last_cross = -1
    for i in range(n - 1):  # the smallest phase margin over the 0 dB crossings
        if (mag[i] - 1.0) * (mag[i + 1] - 1.0) <= 0.0:
            last_cross = i
            f = (1.0 - mag[i]) / (mag[i + 1] - mag[i]) if mag[i + 1] != mag[i] else 0.0
            p = math.degrees(ph[i] + f * (ph[i + 1] - ph[i])) + 180.0
            p = _pymod(p + 180.0, 360.0) - 180.0
            if abs(p) < abs(pm):
                pm = p
    gm = math.inf
    start = last_cross if last_cross >= 0 else 0
    turn = -1
    for i in range(start, n - 1):  # the first -180 deg (mod 360) crossing after it
        k0 = (ph[i] + math.pi) / (2 * math.pi)
        k1 = (ph[i + 1] + math.pi) / (2 * math.pi)
        if math.floor(k0) != math.floor(k1):
            turn = i
            break
    if turn >= 0:
        i = turn
        k0 = (ph[i] + math.pi) / (2 * math.pi)
        k1 = (ph[i + 1] + math.pi) / (2 * math.pi)
        target = math.floor(max(k0, k1)) * 2 * math.pi - math.pi
        f = (target - ph[i]) / (ph[i + 1] - ph[i])
        m = mag[i] + f * (mag[i + 1] - mag[i])
        gm = -20.0 * math.log10(m) if m > 0 else math.inf
    elif (
        abs(_pymod(ph[n - 1] + math.pi, 2 * math.pi)) < 1e-6
        or abs(L[n - 1].imag) < 1e-9 * mag[n - 1]
    ):
        if L[n - 1].real < 0:
            gm = -20.0 * math.log10(mag[n - 1])
    return gm, pm


@njit(cache=True)
def _margins_many(A, B, C, D, z, ctrl, delay, stable, out):
    plants, n = A.shape[0], A.shape[1]
    points = z.size
    h = np.empty(points, np.complex128)
    L = np.empty(points, np.complex128)
    M = np.empty((n, n + 1), np.complex128)
    mag, ph = np.empty(points), np.empty(points)
    for p in range(plants):
        if not np.any(stable[:, p]):
            continue
        _plant_response(A[p], B[p], C[p], D[p], z, h, M)
        for k in range(ctrl.shape[0]):
            if stable[k, p]:
                for w in range(points):
                    L[w] = ctrl[k, w] * h[w] * delay[k, w]
                out[k, p, 0], out[k, p, 1] = _margins(L, mag, ph)


def grid_margins_many(
    plants: list[tuple],
    z: np.ndarray,
    controllers: np.ndarray,
    delays: np.ndarray,
    stable: np.ndarray,
) -> np.ndarray:
    """Gain [dB] and phase margin [deg] of every controller on every plant on a frequency grid:
    ``(controllers, plants, 2)``, ``inf`` without a crossing, NaN where ``stable`` is False.

    The compiled :func:`hydrocli.control.design.margins_on_grid_many`: each plant's frequency
    response ``C (zI - A)^-1 B + D`` by Gaussian elimination with partial pivoting (LAPACK's
    method, its sums in another order: the margins agree with the reference to about 1e-13
    relative, tested to 1e-12), then the crossings as ``_grid_margins`` finds them.
    """
    out = np.full((controllers.shape[0], len(plants), 2), np.nan)
    if not plants:
        return out
    A = np.ascontiguousarray([p[0] for p in plants], dtype=float)
    B = np.ascontiguousarray([p[1] for p in plants], dtype=float)
    C = np.ascontiguousarray([p[2] for p in plants], dtype=float)
    D = np.array([float(p[3]) for p in plants])
    _margins_many(
        A, B, C, D, np.ascontiguousarray(z, dtype=complex),
        np.ascontiguousarray(controllers, dtype=complex),
        np.ascontiguousarray(delays, dtype=complex), np.ascontiguousarray(stable), out,
    )  # fmt: skip
    return out


@njit(cache=True)
def noise_gain_estimate(M, B, ce, alpha, delay):
    """:func:`hydrocli.control.design.noise_gain` of a stable loop, compiled [V/V].

    ``ce`` is ``kp + ki + kd (1 - a)``, the PID's gain on the present error. The same noise
    input, :func:`gramian` and quadratic form as the reference, its sums in another order (about
    1e-15 relative apart, tested to 1e-12).
    """
    m, n = M.shape[0], B.size
    b = np.zeros(m)  # d state(k+1) / d noise(k)
    b[n], b[n + 1], b[n + 2] = -ce, -1.0, -(1.0 - alpha)
    if delay:
        b[n + 3] = -ce
    else:
        for i in range(n):
            b[i] = -ce * B[i]
    W = gramian(M, np.outer(b, b))
    q = ce * ce
    for i in range(m):
        for j in range(m):
            q += M[n, i] * W[i, j] * M[n, j]
    return math.sqrt(max(0.0, q))
