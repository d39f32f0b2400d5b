"""The pressure sweep's computation: the swept grid, its closed-loop runs, each loop's
stability on its linearisation, and the force error of every step."""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from hydrocli.control.design import closed_loop_poles
from hydrocli.control.pid import PID
from hydrocli.errors import InputError
from hydrocli.manifest import Bench
from hydrocli.plant import nonlinear as nl
from hydrocli.plant.linear import from_physical
from hydrocli.plant.params import PlantParams
from hydrocli.stages.base import StageContext
from hydrocli.stages.physics import pid_settings, plant_params, pressure_ceiling
from hydrocli.stages.pressure_sweep.params import MEASURES, Params

__all__ = [
    "Grid",
    "default_band",
    "error_measures",
    "errors",
    "grid",
    "loop_radii",
    "make_grid",
    "max_load",
    "simulate",
    "simulate_cells",
]


def max_load(params: Params, bench: Bench, inputs: dict[str, Any] | None = None) -> float:
    """The largest force the sweep aims at: the manifest's, sizing's, or the sensor range [N]."""
    if params.max_load is not None:
        return float(params.max_load)
    sizing = (inputs or {}).get("sizing")
    req = getattr(sizing, "results", {}).get("requirements") if sizing is not None else None
    if isinstance(req, dict) and "max_load" in req:
        return float(req["max_load"]["value"])
    return float(bench.sensor.range)


def default_band(plant: PlantParams, bench: Bench, load: float) -> tuple[float, float]:
    """The default swept supply pressures' range [Pa], from the bench.

    From the lowest supply that holds ``load`` (``p_L = load / A_p``) plus the supply and
    return lines' loss at the valve's rated flow (capped by the pump's), ``(k_s + k_r) q^2``,
    up to the bench's ceiling (:func:`hydrocli.stages.physics.pressure_ceiling`): the study
    does not run the bench above its ratings unless the manifest lists such pressures (and
    then a check says so).  An :class:`~hydrocli.errors.InputError` when the ceiling does not
    reach the load.
    """
    p_L = load / plant.A_p
    q = min(plant.Q_n, plant.Q_pump)
    lo = p_L + (plant.k_s + plant.k_r) * q**2
    hi, rule = pressure_ceiling(bench)
    if lo >= hi:
        raise InputError(
            f"pressure_sweep: the max load {load / 1e3:.4g} kN needs a supply of "
            f"{lo / 1e6:.3g} MPa (p_L {p_L / 1e6:.3g} MPa + line losses); the bench's ceiling "
            f"is {rule}: give stages.pressure_sweep.pressures (runs above the ratings are "
            "then flagged), a smaller max_load or a larger cylinder"
        )
    return lo, hi


def grid(
    params: Params, bench: Bench, inputs: dict[str, Any] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The swept pressures (sorted) [Pa] and step forces [N]: the manifest's, or the
    bench-relative defaults (``inputs``: a cylinder or max load from sizing)."""
    load = max_load(params, bench, inputs)
    if params.pressures is None:
        lo, hi = default_band(plant_params(bench, inputs), bench, load)
        pressures = np.linspace(lo, hi, params.points)
    else:
        pressures = np.asarray(params.pressures, dtype=float)
    if params.forces is None:
        forces = load * np.arange(1, params.force_points + 1) / params.force_points
    else:
        forces = np.asarray(params.forces, dtype=float)
    return np.sort(pressures), forces


@dataclass(frozen=True)
class Grid:
    """The swept grid and how each pressure is simulated.

    Attributes
    ----------
    pressures : ndarray
        Swept pressures as given (settled supply or cracking, see ``pressure_is``) [Pa].
    cracking, supply : ndarray
        Relief cracking setting simulated, and the settled supply it gives, per pressure [Pa].
    max_force : ndarray
        ``A_p`` x settled supply, per pressure [N].
    forces : ndarray
        Step force commands [N].
    ref : ndarray
        ``(forces, samples)`` force command, preload then step [N].
    sample_time : float
        Controller sample time [s].
    """

    pressures: np.ndarray
    cracking: np.ndarray
    supply: np.ndarray
    max_force: np.ndarray
    forces: np.ndarray
    ref: np.ndarray
    sample_time: float


def make_grid(params: Params, ctx: StageContext, plant: PlantParams) -> Grid:
    """The stage's :class:`Grid` on ``plant``."""
    ts = float(ctx.controller.sample_time)
    pressures, forces = grid(params, ctx.bench, ctx.inputs)
    n_pre = int(round(params.preload_time / ts))
    n_step = max(2, int(round(params.duration / ts)))
    if params.pressure_is == "supply":
        cracking = nl.cracking_for_supply(plant, pressures)
    else:
        cracking = pressures.copy()
    ref = np.empty((forces.size, n_pre + n_step))
    ref[:, :n_pre] = params.preload
    ref[:, n_pre:] = forces[:, None]
    return Grid(
        pressures,
        cracking,
        nl.settled_supply_pressure(plant, cracking),
        nl.max_force(plant, cracking),
        forces,
        ref,
        ts,
    )


def simulate_cells(
    rows: np.ndarray, plant, controller, n_pre: int, n: int, preload: float
) -> np.ndarray:
    """``(cells, n)`` force responses [N] of cells ``[cracking, force, noise(n) if any]``.

    Picklable for the executors.  The reference (``preload`` for ``n_pre`` samples, then the
    step) is rebuilt here from the cell's force rather than shipped: a batch sent to a worker
    then carries 2 numbers per cell, plus the noise only when there is any.
    """
    ref = np.empty((rows.shape[0], n))
    ref[:, :n_pre] = preload
    ref[:, n_pre:] = rows[:, 1:2]
    noise = rows[:, 2:] if rows.shape[1] > 2 else None
    res = nl.simulate_closed_loop(plant, controller, ref, rows[:, 0], noise=noise)
    return res.force


def simulate(params: Params, ctx: StageContext, plant: PlantParams, g: Grid) -> np.ndarray:
    """Every cell's force response, ``(pressures, forces, samples)`` [N]."""
    nP, nF = g.pressures.size, g.forces.size
    n = g.ref.shape[1]
    noise = float(ctx.bench.sensor.noise)
    # one row per (pressure, force) cell: cracking setting, force, then any sensor noise --
    # drawn here, before batching, so the result cannot depend on the executor
    rows = np.empty((nP * nF, 2 + (n if noise > 0 else 0)))
    rows[:, 0] = np.repeat(g.cracking, nF)
    rows[:, 1] = np.tile(g.forces, nP)
    if noise > 0:
        rows[:, 2:] = ctx.rng("noise").normal(0.0, noise, (nP * nF, n))
    batch = partial(
        simulate_cells,
        plant=plant,
        controller=pid_settings(ctx.controller),
        n_pre=int(round(params.preload_time / g.sample_time)),
        n=n,
        preload=float(params.preload),
    )
    with ctx.progress("pressure sweep", nP * nF) as task:
        parts = ctx.executor.map_batches(batch, rows, batch_size=nF, progress=task)
    return np.concatenate(parts).reshape(nP, nF, n)


def loop_radii(plant: PlantParams, g: Grid, controller: Any) -> np.ndarray:
    """Largest closed-loop pole magnitude of every cell's loop on its linearisation,
    ``(pressures, forces)``; NaN where the force is beyond ``A_p p_s``.

    The study's PID on the bench's linearisation (Eq. 12 with the spool lag) at the cell's
    settled supply and load pressure ``F / A_p``: ``>= 1`` is a loop that does not settle
    there (the nonlinear run limit-cycles against the valve's limits instead).
    """
    pid = PID.from_settings(controller)
    rho = np.full((g.supply.size, g.forces.size), np.nan)
    for i, p_s in enumerate(g.supply):
        for j, f in enumerate(g.forces):
            if abs(f) / plant.A_p < p_s:
                model = from_physical(plant, float(p_s), float(f) / plant.A_p, valve_lag=True)
                rho[i, j] = float(np.max(np.abs(closed_loop_poles(model, pid))))
    return rho


def error_measures(
    force: np.ndarray, ref: float, sample_time: float, late_window: float
) -> dict[str, np.ndarray]:
    """Force error of step responses ``force`` (..., n_samples) [N], from the step to ``ref``.

    ``iae`` = sum |e| T_s [N s]; ``late_mean_abs`` = mean |e| over the last ``late_window``
    [N]; ``peak`` = |max F - ref| [N], the overshoot if the response passes the command, the
    shortfall if it never reaches it.
    """
    e = np.abs(ref - force)
    n_late = max(1, int(round(late_window / sample_time)))
    return {
        "iae": e.sum(axis=-1) * sample_time,
        "late_mean_abs": e[..., -n_late:].mean(axis=-1),
        "peak": np.abs(force.max(axis=-1) - ref),
    }


def errors(params: Params, g: Grid, resp: np.ndarray) -> dict[str, np.ndarray]:
    """Each measure of :func:`error_measures`, ``(pressures, forces)``, after the preload."""
    n_pre = int(round(params.preload_time / g.sample_time))
    after = resp[:, :, n_pre:]
    out = {m: np.empty((g.pressures.size, g.forces.size)) for m in MEASURES}
    for j, f in enumerate(g.forces):
        for m, v in error_measures(after[:, j], f, g.sample_time, params.late_window).items():
            out[m][:, j] = v
    return out
