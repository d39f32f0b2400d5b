"""Sampled-data closed loops of a PID or BP-PID around a linear plant.

:func:`simulate_loop` closes the loop around a linear plant discretised with a zero-order hold
at the sample time (:func:`hydrocli.plant.linear.zoh`).  At sample ``k`` the controller reads
``y(k) (+ noise)``, computes ``u(k)``, and ``u(k) (+ disturbance)`` is held until ``k + 1``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hydrocli.control import kernels
from hydrocli.control.bppid import BPPID
from hydrocli.control.pid import PID, discretise_plant, map_state

__all__ = ["simulate_loop", "step_response"]


def _generic_segment(plant, x, controller, r, noise, dist, y_out, u_out, e_out, g_out, k0):
    """The readable reference loop: ``controller.update`` once per sample, in Python."""
    A, B, C, D = plant
    u_prev = 0.0 if k0 == 0 else u_out[k0 - 1]
    for k in range(k0, k0 + r.size):
        y = float(C @ x) + D * u_prev
        ym = y + noise[k]
        u = controller.update(float(r[k - k0]), ym)
        x = A @ x + B * (u + dist[k])
        y_out[k], u_out[k], e_out[k] = y, u, r[k - k0] - ym
        g_out[k] = controller.gains
        u_prev = u
    return x


def simulate_loop(
    model: Any,
    controller: Any,
    r: np.ndarray,
    sample_time: float,
    noise: np.ndarray | None = None,
    disturbance: np.ndarray | None = None,
    plant_change: tuple[float, Any] | None = None,
    reset: bool = True,
    compiled: bool = True,
) -> dict[str, np.ndarray]:
    """Closed loop of ``controller`` around ``model`` sampled with a zero-order hold:
    ``t, r, y, u, e`` and ``gains`` per sample.

    ``noise`` [V] is added to what the controller reads (``y`` stays the true output, ``e`` is
    the error the controller saw); ``disturbance`` [V] to the plant input; ``plant_change``
    switches plants at a time [s], the state mapped by :func:`map_state`. ``compiled`` runs a
    PID or BPPID in :mod:`hydrocli.control.kernels`; False (or any other controller with
    ``reset``, ``update`` and ``gains``) runs ``controller.update`` per sample in Python, the
    readable reference.
    """
    r = np.ascontiguousarray(r, dtype=float)
    n = r.size
    cts = getattr(controller, "sample_time", sample_time)
    if not math.isclose(cts, sample_time, rel_tol=1e-9):
        raise ValueError(f"controller sample_time {cts} differs from the loop's {sample_time}")
    noise = np.zeros(n) if noise is None else np.ascontiguousarray(noise, dtype=float)
    dist = np.zeros(n) if disturbance is None else np.ascontiguousarray(disturbance, dtype=float)
    if noise.shape != r.shape or dist.shape != r.shape:
        raise ValueError("noise and disturbance must have the same length as r")
    if reset:
        controller.reset()
    plants = [(0, discretise_plant(model, sample_time))]
    if plant_change is not None:
        k_sw = int(round(plant_change[0] / sample_time))
        if 0 < k_sw < n:
            plants.append((k_sw, discretise_plant(plant_change[1], sample_time)))
    t = np.arange(n) * sample_time
    if compiled and _has_kernel(controller):
        change: list[tuple[int, tuple] | None] | None = (
            [(plants[1][0], plants[1][1])] if len(plants) > 1 else None
        )
        sim = kernels.simulate_batch([plants[0][1]], controller, r, noise, dist, change)
        kernels.unpack(controller, *(a[0] for a in sim["state"]))
        y, u, e, g = (sim[k][0] for k in ("y", "u", "e", "gains"))
        return {"t": t, "r": r.copy(), "y": y, "u": u, "e": e, "gains": g}
    out = {k: np.zeros(n) for k in ("y", "u", "e")}
    gains = np.zeros((n, 3))
    x = np.zeros(plants[0][1][0].shape[0])
    for i, (k0, plant) in enumerate(plants):
        k1 = plants[i + 1][0] if i + 1 < len(plants) else n
        if i:
            x = map_state(x, plants[i - 1][1], plant)
        x = _generic_segment(
            plant, x, controller, r[k0:k1], noise, dist, out["y"], out["u"], out["e"], gains, k0
        )
    return {"t": t, "r": r.copy(), "y": out["y"], "u": out["u"], "e": out["e"], "gains": gains}


def _has_kernel(controller: Any) -> bool:
    """A PID or BPPID exactly (a subclass may change ``update``: it runs the reference)."""
    if type(controller) is PID:
        return True

    return type(controller) is BPPID


def step_response(
    model: Any,
    controller: Any,
    amplitude: float = 1.0,
    duration: float = 1.0,
    sample_time: float | None = None,
) -> dict[str, np.ndarray]:
    """Closed-loop response to a reference step of ``amplitude`` [V] at t = 0 from rest, as
    :func:`simulate_loop` (a ZOH-sampled ``(A, B, C, D)`` is used as is)."""
    ts = controller.sample_time if sample_time is None else sample_time
    n = int(round(duration / ts)) + 1
    return simulate_loop(model, controller, np.full(n, float(amplitude)), ts)
