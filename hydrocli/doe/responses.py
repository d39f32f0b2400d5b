"""Responses of the orthogonal-test runs: each row's linear model in the closed loop.

Every run is the manifest's discrete PID (paper Eq. 19) closing the loop around one
:class:`~hydrocli.plant.linear.LinearModel`, simulated by exact zero-order hold at the
controller's sample time, from rest, for a reference step.  The runs are independent: the stage
hands batches of models to :func:`simulate` through :mod:`hydrocli.executors` and joins the
batches with :func:`concat` (each run is a compiled numba loop of a few milliseconds).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from hydrocli.control.closed_loop import step_response
from hydrocli.control.metrics import step_metrics
from hydrocli.control.pid import PID, discretise_plant
from hydrocli.plant.linear import LinearModel

__all__ = [
    "Runs",
    "pole_radius",
    "radii",
    "first_unstable",
    "simulate",
    "concat",
    "flag_names",
    "sensitivity_models",
    "sensitivities",
]

#: Responses recorded for every run, with units (overshoot relative to the step size).
RESPONSES = {
    "overshoot": "%",
    "rise_time": "s",
    "settling_time": "s",
    "peak": "V",
    "iae": "V*s",
}
#: Run flags (bit mask).
UNSTABLE = 1  # the linear closed loop has a pole on/outside the unit circle, or y diverged
NOT_SETTLED = 2  # never stays inside the 2 % band (settling time NaN)
SATURATED = 4  # the controller output hit its limit (the run is then not purely linear)
FLAGS = {"unstable": UNSTABLE, "not_settled": NOT_SETTLED, "saturated": SATURATED}


@dataclass(frozen=True)
class Runs:
    """Simulated runs.

    Attributes
    ----------
    t : (n,) sample times [s]
    y, u : (runs, n) sensor output [V] and controller output [V]
    values : dict of response name -> (runs,) array (NaN where undefined)
    flags : (runs,) int bit mask of :data:`FLAGS`
    pole_radius : (runs,) largest closed-loop pole magnitude of the linear loop
    """

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    values: dict[str, np.ndarray]
    flags: np.ndarray
    pole_radius: np.ndarray


def pole_radius(plant: tuple[np.ndarray, ...], pid: PID) -> float:
    """Largest |z| of the unsaturated closed loop around a ZOH plant ``(A, B, C, D)``.

    The loop's state is the plant state plus the controller's (v(k-1), e(k-1), d(k-1)); one
    sample of Eq. 19 (as :func:`hydrocli.control.closed_loop.simulate_loop` runs it) with r = 0 is
    a linear map z -> M z, built here column by column; the loop is stable iff max |eig M| < 1.
    """
    A, B, C, D = plant
    n = A.shape[0]
    a, kp, ki, kd = pid.alpha, pid.kp, pid.ki, pid.kd

    def step(z: np.ndarray) -> np.ndarray:
        x, v1, e1, d1 = z[:n], z[n], z[n + 1], z[n + 2]
        e = -(C @ x + D * v1)
        d = a * d1 + (1.0 - a) * (e - e1)
        v = v1 + kp * (e - e1) + kd * (d - d1) + ki * e
        return np.concatenate([A @ x + B * v, [v, e, d]])

    M = np.column_stack([step(col) for col in np.eye(n + 3)])
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def radii(models: Sequence[LinearModel], controller: object) -> np.ndarray:
    """Largest closed-loop pole magnitude of each model's loop (< 1: stable), not simulated."""
    pid = PID.from_settings(controller)
    return np.array([pole_radius(discretise_plant(m, pid.sample_time), pid) for m in models])


def first_unstable(models: Sequence[LinearModel], controller: object) -> int | None:
    """Index of the first model with an unstable loop (pole radius >= 1), or None; no further."""
    pid = PID.from_settings(controller)
    for i, m in enumerate(models):
        if pole_radius(discretise_plant(m, pid.sample_time), pid) >= 1:
            return i
    return None


def sensitivity_models(
    nominal: LinearModel, names: Sequence[str], step: float
) -> list[LinearModel]:
    """The models ``[up_0, down_0, up_1, down_1, ...]`` of a central difference in ln(parameter) at
    ``nominal``: each of ``names`` multiplied by ``exp(+step)`` and ``exp(-step)`` in turn.
    """
    base = nominal.as_dict()
    return [
        nominal.with_(**{n: base[n] * float(np.exp(sign * step))})
        for n in names
        for sign in (1.0, -1.0)
    ]


def sensitivities(runs: Runs, step: float) -> dict[str, np.ndarray]:
    """d(response) / d ln(parameter) from the runs of :func:`sensitivity_models`, per response
    ``(parameters,)``; NaN where either side has no value (unstable or not settled).
    """
    return {k: (v[0::2] - v[1::2]) / (2.0 * step) for k, v in runs.values.items()}


def simulate(
    models: Sequence[LinearModel],
    controller: object,
    amplitude: float,
    duration: float,
    advance: Callable[[int], None] | None = None,
) -> Runs:
    """Closed-loop step response (``amplitude`` [V], ``duration`` [s]) and metrics of every model.

    Unstable runs have every response NaN; runs that never settle have a NaN settling time but
    keep the other responses (they are defined relative to the reference).
    """
    pid = PID.from_settings(controller)
    ys, us, flags, radius = [], [], [], []
    values = {k: np.full(len(models), np.nan) for k in RESPONSES}
    t = np.zeros(0)
    for i, model in enumerate(models):
        plant = discretise_plant(model, pid.sample_time)  # once, for the loop and its poles
        out = step_response(plant, pid, amplitude=amplitude, duration=duration)
        t, y, u = out["t"], out["y"], out["u"]
        rho = pole_radius(plant, pid)
        flag = 0
        if rho >= 1.0 or not np.isfinite(y).all() or np.abs(y).max() > 1e3 * abs(amplitude):
            flag |= UNSTABLE
        if np.abs(u).max() >= pid.output_limit * (1 - 1e-9):
            flag |= SATURATED
        if not flag & UNSTABLE:
            m = step_metrics(t, y, r=amplitude, y0=0.0, u=u)
            row = {
                "overshoot": m.overshoot,
                "rise_time": m.rise_time,
                "settling_time": m.settling_time_2,
                "peak": m.peak,
                "iae": m.iae,
            }
            for k, v in row.items():
                values[k][i] = v
            if not m.settled:
                flag |= NOT_SETTLED
        else:
            flag |= NOT_SETTLED
        ys.append(np.where(np.isfinite(y), y, np.nan))
        us.append(u)
        flags.append(flag)
        radius.append(rho)
        if advance is not None:
            advance(1)
    return Runs(
        t, np.array(ys), np.array(us), values, np.array(flags, dtype=np.int64), np.array(radius)
    )


def concat(parts: Sequence[Runs]) -> Runs:
    """Join the :class:`Runs` of consecutive batches (in batch order)."""
    return Runs(
        parts[0].t,
        np.concatenate([p.y for p in parts]),
        np.concatenate([p.u for p in parts]),
        {k: np.concatenate([p.values[k] for p in parts]) for k in RESPONSES},
        np.concatenate([p.flags for p in parts]),
        np.concatenate([p.pole_radius for p in parts]),
    )


def flag_names(flag: int) -> list[str]:
    """``5`` -> ``["unstable", "saturated"]`` (a bit mask of :data:`FLAGS`)."""
    return [name for name, bit in FLAGS.items() if flag & bit]
