"""The ``pressure_sweep`` stage's computation and its :class:`~hydrocli.stages.base.Stage`;
what it does and what it writes: :mod:`hydrocli.stages.pressure_sweep`."""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
from numpy.polynomial import Polynomial

from hydrocli.control.design import closed_loop_poles
from hydrocli.control.pid import PID
from hydrocli.doe.optimum import (
    SUPPORTED,
    MinimumVerdict,
    Recommendation,
    edge_of,
    judge_minimum,
    recommend_error_power,
    recommend_within_best,
)
from hydrocli.errors import InputError
from hydrocli.manifest import Bench
from hydrocli.outputs import check, checks_failed
from hydrocli.plant import nonlinear as nl
from hydrocli.plant.context import at_relief, at_supply
from hydrocli.plant.linear import from_physical
from hydrocli.plant.params import PlantParams
from hydrocli.stages.base import Dataset, Stage, StageContext, StageOutput
from hydrocli.stages.physics import (
    pid_settings,
    plant_params,
    pressure_ceiling,
    rating_check,
    record_controller,
)
from hydrocli.stages.pressure_sweep.figures import figures
from hydrocli.stages.pressure_sweep.params import (
    LOAD_PRESSURE_RATIO,
    MEASURES,
    REQUIRES,
    UNITS,
    Params,
)
from hydrocli.stages.pressure_sweep.report import REPORT
from hydrocli.stages.pressure_sweep.results import RESULT_KEYS
from hydrocli.stages.pressure_sweep.summary import summary_markdown

__all__ = [
    "STAGE",
    "REQUIRES",
    "Params",
    "default_band",
    "Grid",
    "operating_choice",
    "hydraulic_power",
    "recommendations",
    "max_load",
    "error_measures",
    "fitted_minimum",
    "grid",
    "simulate_cells",
    "loop_radii",
    "run",
    "figures",
    "summary_markdown",
]


def max_load(params: Params, bench: Bench, inputs: dict[str, Any] | None = None) -> float:
    """The largest force the sweep aims at: the manifest's, sizing's, or the sensor range.

    Parameters
    ----------
    params : Params
        The stage's parameters.
    bench : Bench
        The manifest's bench.
    inputs : dict, optional
        The stage's ``ctx.inputs`` (the sizing artefact, if read).

    Returns
    -------
    float
        [N].
    """
    if params.max_load is not None:
        return float(params.max_load)
    sizing = (inputs or {}).get("sizing")
    req = getattr(sizing, "results", {}).get("requirements") if sizing is not None else None
    if isinstance(req, dict) and "max_load" in req:
        return float(req["max_load"]["value"])
    return float(bench.sensor.range)


def default_band(plant: PlantParams, bench: Bench, load: float) -> tuple[float, float]:
    """The default swept supply pressures' range, from the bench.

    From the lowest supply that holds ``load`` (``p_L = load / A_p``) plus the supply and
    return lines' loss at the valve's rated flow (capped by the pump's), ``(k_s + k_r) q^2``,
    up to the bench's ceiling (:func:`hydrocli.stages.physics.pressure_ceiling`: the relief
    setting, the cylinder's rating, what the motor drives): the study does not run the bench
    above its ratings unless the manifest lists such pressures (and then a check says so).

    Parameters
    ----------
    plant : PlantParams
        The bench's plant.
    bench : Bench
        The manifest's bench.
    load : float
        The max load [N].

    Returns
    -------
    lo, hi : float
        [Pa].

    Raises
    ------
    hydrocli.errors.InputError
        When the bench's ceiling does not reach the load (one line).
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
    """The swept pressures (sorted) and step forces: the manifest's, or the bench-relative
    defaults.

    Parameters
    ----------
    params : Params
        The stage's parameters.
    bench : Bench
        The manifest's bench (see :func:`default_band` and :func:`max_load`).
    inputs : dict, optional
        The stage's ``ctx.inputs`` (a cylinder or max load from sizing).

    Returns
    -------
    pressures, forces : ndarray
        [Pa] and [N].
    """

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


# --------------------------------------------------------------------------- analysis
def error_measures(
    force: np.ndarray, ref: float, sample_time: float, late_window: float
) -> dict[str, np.ndarray]:
    """Force error of step responses ``force`` (..., n_samples) after a step to ``ref``.

    Parameters
    ----------
    force : numpy.ndarray
        Force responses [N], shaped ``(..., n_samples)``, starting at the step.
    ref : float
        The commanded force after the step [N].
    sample_time : float
        Sample period of ``force`` [s].
    late_window : float
        Length of the final window that ``late_mean_abs`` averages over [s].

    Returns
    -------
    dict
        ``iae`` = sum |e| T_s [N s]; ``late_mean_abs`` = mean |e| over the last
        ``late_window`` [N]; ``peak`` = |max F - ref| [N], the overshoot if the response
        passes the command, the shortfall if it never reaches it.
    """

    e = np.abs(ref - force)
    n_late = max(1, int(round(late_window / sample_time)))
    return {
        "iae": e.sum(axis=-1) * sample_time,
        "late_mean_abs": e[..., -n_late:].mean(axis=-1),
        "peak": np.abs(force.max(axis=-1) - ref),
    }


def fitted_minimum(p: np.ndarray, y: np.ndarray, degree: int, n_eval: int = 2001) -> dict[str, Any]:
    """Fit ``y(p)`` with a polynomial and find its minimum on the swept range.

    Parameters
    ----------
    p : numpy.ndarray
        Swept pressures [Pa].
    y : numpy.ndarray
        The summed error at each pressure (unit of the error measure).
    degree : int
        Degree of the fitted polynomial.
    n_eval : int, optional
        Points of the dense grid searched for the minimum, besides the stationary points.

    Returns
    -------
    dict
        ``pressure`` of the minimum [Pa], ``value`` there, ``interior`` (a stationary point
        inside the range, not an end), ``coefficients`` (in the fit's scaled domain, as numpy's
        ``Polynomial.fit``), ``domain``, and ``r2`` (coefficient of determination).
    """

    poly = Polynomial.fit(p, y, degree)
    lo, hi = float(np.min(p)), float(np.max(p))
    grid = np.linspace(lo, hi, n_eval)
    roots = poly.deriv().roots()
    real = roots[np.abs(roots.imag) < 1e-9].real
    # the ends, a dense grid and the exact stationary points inside the range
    cands = np.concatenate([[lo, hi], grid, real[(real > lo) & (real < hi)]])
    vals = poly(cands)
    k = int(np.argmin(vals))
    span = hi - lo
    at_edge = min(abs(cands[k] - lo), abs(cands[k] - hi)) <= 1e-6 * span
    resid = y - poly(p)
    ss = float(np.sum((y - np.mean(y)) ** 2))
    return {
        "degree": degree,
        "pressure": float(cands[k]),
        "value": float(vals[k]),
        "interior": bool(not at_edge),
        "coefficients": [float(c) for c in poly.coef],
        "domain": [float(d) for d in poly.domain],
        "r2": float(1.0 - np.sum(resid**2) / ss) if ss > 0 else 1.0,
    }


def simulate_cells(
    rows: np.ndarray, plant, controller, n_pre: int, n: int, preload: float
) -> np.ndarray:
    """Force responses of sweep cells ``[cracking, force, noise(n) if any]`` (one batch).

    Picklable for the executors.  The reference (``preload`` for ``n_pre`` samples, then the
    step) is rebuilt here from the cell's force rather than shipped: a batch sent to a worker
    then carries 2 numbers per cell, plus the noise only when there is any.

    Parameters
    ----------
    rows : numpy.ndarray
        One row per cell: relief cracking pressure [Pa], step force [N], then ``n`` samples of
        sensor noise [N] when the bench has any.
    plant : hydrocli.plant.params.PlantParams
        The plant.
    controller : hydrocli.manifest.ControllerConfig
        The PID settings run in closed loop.
    n_pre : int
        Samples of the preload before the step.
    n : int
        Samples per response in total.
    preload : float
        Force held before the step [N].

    Returns
    -------
    numpy.ndarray
        ``(cells, n)`` force responses [N].
    """

    ref = np.empty((rows.shape[0], n))
    ref[:, :n_pre] = preload
    ref[:, n_pre:] = rows[:, 1:2]
    noise = rows[:, 2:] if rows.shape[1] > 2 else None
    res = nl.simulate_closed_loop(plant, controller, ref, rows[:, 0], noise=noise)
    return res.force


def _reference(params: Params, forces: np.ndarray, n_pre: int, n_step: int) -> np.ndarray:

    ref = np.empty((forces.size, n_pre + n_step))
    ref[:, :n_pre] = params.preload
    ref[:, n_pre:] = forces[:, None]
    return ref


# --------------------------------------------------------------------------- stage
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


def _grid(params: Params, ctx: StageContext, plant: PlantParams) -> Grid:

    ts = float(ctx.controller.sample_time)
    pressures, forces = grid(params, ctx.bench, ctx.inputs)
    n_pre = int(round(params.preload_time / ts))
    n_step = max(2, int(round(params.duration / ts)))
    if params.pressure_is == "supply":
        cracking = nl.cracking_for_supply(plant, pressures)
    else:
        cracking = pressures.copy()
    return Grid(
        pressures,
        cracking,
        nl.settled_supply_pressure(plant, cracking),
        nl.max_force(plant, cracking),
        forces,
        _reference(params, forces, n_pre, n_step),
        ts,
    )


def _simulate(params: Params, ctx: StageContext, plant: PlantParams, g: Grid) -> np.ndarray:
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
    """Largest closed-loop pole magnitude of every cell's loop on its linearisation.

    The study's PID on the bench's linearisation (Eq. 12 with the spool lag) at the cell's
    settled supply and load pressure ``F / A_p``: ``>= 1`` is a loop that does not settle
    there (the nonlinear run limit-cycles against the valve's limits instead).

    Parameters
    ----------
    plant : PlantParams
        The bench's plant.
    g : Grid
        The swept grid (settled supplies [Pa], forces [N]).
    controller : LoopController
        The study's PID.

    Returns
    -------
    numpy.ndarray
        ``(pressures, forces)``; NaN where the force is beyond ``A_p p_s``.
    """
    pid = PID.from_settings(controller)
    rho = np.full((g.supply.size, g.forces.size), np.nan)
    for i, p_s in enumerate(g.supply):
        for j, f in enumerate(g.forces):
            if abs(f) / plant.A_p < p_s:
                model = from_physical(plant, float(p_s), float(f) / plant.A_p, valve_lag=True)
                rho[i, j] = float(np.max(np.abs(closed_loop_poles(model, pid))))
    return rho


def run(params: Params, ctx: StageContext) -> StageOutput:
    """Simulate the grid, measure the errors, fit the summed error, choose the pressure.

    Parameters
    ----------
    params : Params
        The stage's manifest keys (pressures [Pa], forces [N], durations [s], fit degrees).
    ctx : hydrocli.stages.base.StageContext
        Bench and controller of the closed loop; ``ctx.inputs`` may hold sizing's cylinder
        and max load; ``ctx.executor`` runs the batches of cells.

    Returns
    -------
    hydrocli.stages.base.StageOutput
        The grid (pressures [Pa], forces [N]), each cell's step response [N], the error
        measures per cell and summed per pressure; ``results`` with the fitted optimum
        pressure [Pa] per measure and degree, its verdict, the operating pressure passed on
        (and the rule that chose it), and the checks.

    Raises
    ------
    hydrocli.errors.InputError
        When the default band is empty: no settable pressure reaches the max load.
    """

    plant = plant_params(ctx.bench, ctx.inputs)  # a cylinder left to sizing comes from it
    g = _grid(params, ctx, plant)
    rho = loop_radii(plant, g, ctx.controller)
    stable = ~np.any(rho >= 1.0, axis=1)  # NaN (unreachable) cells are not unstable
    if stable.sum() < params.degree + 1:
        iw, jw = (int(k) for k in np.unravel_index(int(np.nanargmax(rho)), rho.shape))
        raise InputError(
            f"pressure_sweep: the study's PID is unstable on the bench's linearisation at "
            f"{int((rho >= 1).sum())} of {rho.size} cells (|z| up to {rho[iw, jw]:.3g} at "
            f"{g.supply[iw] / 1e6:.4g} MPa, {g.forces[jw] / 1e3:.4g} kN): only "
            f"{int(stable.sum())} pressures are left for a degree-{params.degree} fit; "
            "retune controller.kp/ki/kd or narrow stages.pressure_sweep.pressures"
        )
    resp = _simulate(params, ctx, plant, g)
    n_pre = int(round(params.preload_time / g.sample_time))
    after = resp[:, :, n_pre:]
    nP, nF = g.pressures.size, g.forces.size
    errors = {m: np.empty((nP, nF)) for m in MEASURES}
    for j, f in enumerate(g.forces):
        for m, v in error_measures(after[:, j], f, g.sample_time, params.late_window).items():
            errors[m][:, j] = v
    out = _output(params, plant, g, resp, errors, stable)
    out.datasets["loop_radius"] = Dataset(
        rho, "", "largest closed-loop pole |z| on the cell's linearisation (>= 1: unstable)"
    )
    out.results["checks"] += [
        _stable_check(rho, g),
        rating_check(ctx.bench, float(g.cracking.max()), "the highest swept relief setting"),
    ]
    out.results["checks_failed"] = checks_failed(out.results["checks"])
    out.results["unstable_pressures"] = [float(p) for p in g.pressures[~stable]]
    return record_controller(out, ctx)


def _datasets(params: Params, g: Grid, resp: np.ndarray, errors: dict) -> dict[str, Dataset]:

    crit = params.criterion
    unreachable = np.abs(g.forces)[None, :] > g.max_force[:, None]
    ds: dict[str, Dataset] = {
        "pressures": Dataset(
            g.pressures,
            "Pa",
            "relief operating pressures swept (settled supply)"
            if params.pressure_is == "supply"
            else "relief cracking settings",
        ),
        "cracking_pressures": Dataset(g.cracking, "Pa", "relief cracking setting simulated"),
        "supply_pressures": Dataset(g.supply, "Pa", "settled supply pressure, valve closed"),
        "max_force": Dataset(g.max_force, "N", "A_p * settled supply pressure: largest force"),
        "forces": Dataset(g.forces, "N", "step force commands"),
        "unreachable": Dataset(
            unreachable.astype(np.uint8),
            "",
            "1 where the command exceeds A_p p_s (pressure x force)",
        ),
        "summed_error": Dataset(
            errors[crit].sum(axis=1), UNITS[crit], f"{crit} summed over forces, per pressure"
        ),
        "response/t": Dataset(
            np.arange(g.ref.shape[1]) * g.sample_time, "s", "time (step at preload_time)"
        ),
        "response/force": Dataset(resp, "N", "cylinder force A_p (p1 - p2), pressure x force x t"),
    }
    for m in MEASURES:
        ds[f"error/{m}"] = Dataset(errors[m], UNITS[m], f"{m} per pressure x force")
        ds[f"summed/{m}"] = Dataset(errors[m].sum(axis=1), UNITS[m], f"{m} summed over forces")
    return ds


def _output(
    params: Params, plant: PlantParams, g: Grid, resp: np.ndarray, errors: dict, stable: Any
) -> StageOutput:
    """Fit, judge and choose on the pressures whose every loop is stable (``stable``)."""
    crit = params.criterion
    pressures, forces = g.pressures[stable], g.forces
    summed = {m: errors[m][stable].sum(axis=1) for m in MEASURES}
    y = summed[crit]
    degrees = sorted({*params.fit_degrees, params.degree})
    fits = {d: fitted_minimum(pressures, y, d, params.fit_points) for d in degrees}
    chosen = fits[params.degree]
    p_opt = chosen["pressure"]
    raw_best = int(np.argmin(y))
    p_L_max = float(np.max(np.abs(forces)) / plant.A_p)
    ds = _datasets(params, g, resp, errors)
    fine = np.linspace(pressures.min(), pressures.max(), 201)
    ds["fit/pressure"] = Dataset(fine, "Pa", "pressures where the fitted curves are evaluated")
    for d, fit in fits.items():
        poly = Polynomial(fit["coefficients"], domain=fit["domain"])
        ds[f"fit/degree_{d}"] = Dataset(poly(fine), UNITS[crit], f"degree-{d} fit of summed error")
    minima = [f["pressure"] for f in fits.values()]
    judged = {d: _judge(pressures, y, f["pressure"], params.tie_tolerance) for d, f in fits.items()}
    verdict = judged[params.degree]
    power_all = hydraulic_power(plant, g.supply)
    ds["hydraulic_power"] = Dataset(
        power_all, "W", "p_s x the pump's delivery at p_s, per pressure"
    )
    power = power_all[stable]
    op_pressure, rule, chosen_by = _choose(params, pressures, y, power, verdict, p_opt, p_L_max)
    pick = chosen_by["rule_pressure"]
    limit = LOAD_PRESSURE_RATIO * op_pressure
    op = (at_supply if params.pressure_is == "supply" else at_relief)(
        plant, op_pressure, "pressure_sweep", rule
    )
    unreachable = ds["unreachable"].data.astype(bool)
    checks = [
        _load_check(p_L_max, limit, float(pressures.max())),
        *(
            _optimum_checks(verdict, params.degree, crit)
            if params.recommend == "fitted_minimum"
            else []
        ),
        _inside_check(pressures, pick, raised=op_pressure > pick),
    ]
    results = {
        **chosen_by,
        "hydraulic_power": {
            "at_recommended": float(np.interp(op_pressure, pressures, power)),
            "at_highest": float(power[-1]),
            "saved": float(power[-1] - np.interp(op_pressure, pressures, power)),
        },
        "criterion": crit,
        "degree": params.degree,
        "optimal_pressure": p_opt,
        "optimal_pressure_interior": chosen["interior"],
        "raw_best_pressure": float(pressures[raw_best]),
        "raw_best_at_edge": bool(raw_best in (0, pressures.size - 1)),
        "operating_pressure": op.supply_pressure,
        "relief_setting": op.relief_setting,
        "operating_pressure_rule": rule,
        "fits": {
            str(d): {
                **{k: f[k] for k in ("pressure", "value", "interior", "r2")},
                "minimum": judged[d].verdict,
            }
            for d, f in fits.items()
        },
        "optimum_verdict": verdict.as_dict(),
        "fitted_minimum_spread": float(max(minima) - min(minima)),
        "by_measure": _by_measure(params, pressures, summed),
        "monotonic": _trend(y),
        "summed_error": {m: [float(v) for v in errors[m].sum(axis=1)] for m in MEASURES},
        "error_units": UNITS,
        "unreachable": [
            [float(g.pressures[i]), float(forces[j])]
            for i, j in zip(*np.nonzero(unreachable), strict=True)
        ],
        "load_pressure_check": {
            "max_force": float(np.max(np.abs(forces))),
            "p_L_max": p_L_max,
            "limit": limit,
            "ratio": LOAD_PRESSURE_RATIO,
            "passed": bool(p_L_max <= limit),
            "supply_needed": p_L_max / LOAD_PRESSURE_RATIO,
        },
        "checks": checks,
        "checks_failed": checks_failed(checks),
        "note": _note(p_opt, chosen["interior"], pressures[raw_best], minima, _trend(y))
        + f" Fitted minimum {verdict.verdict}: {verdict.reason}. Passed on: {rule}.",
    }
    return StageOutput(ds, results)


def _choose(
    params: Params,
    pressures: np.ndarray,
    y: np.ndarray,
    power: np.ndarray,
    verdict: MinimumVerdict,
    p_opt: float,
    p_L_max: float,
) -> tuple[float, str, dict[str, Any]]:
    """The pressure passed on, its rule in words, and every rule's answer (for the results)."""

    fit_pressure, fit_rule = operating_choice(verdict, p_opt, float(pressures[np.argmin(y)]))
    recs = recommendations(params, pressures, y, power)
    if params.recommend == "fitted_minimum":
        op_pressure, rule = fit_pressure, f"the fitted-minimum criterion: {fit_rule}"
    else:
        rec = recs[params.recommend]
        op_pressure, rule = rec.pressure, f"{rec.rule}: {rec.reason}"
    pick = op_pressure
    floor = p_L_max / LOAD_PRESSURE_RATIO
    if params.load_rule and op_pressure < floor <= float(pressures.max()):
        op_pressure = floor
        rule += f"; raised to p_L(max load) / (2/3) = {floor / 1e6:.4g} MPa (the 2/3 design rule)"
    return (
        op_pressure,
        rule,
        {
            "recommend": params.recommend,
            "recommended_pressure": op_pressure,
            "rule_pressure": pick,
            "recommendations": {
                **{k: r.as_dict() for k, r in recs.items()},
                "fitted_minimum": {"pressure": fit_pressure, "reason": fit_rule},
            },
        },
    )


def hydraulic_power(plant: PlantParams, supply: np.ndarray) -> np.ndarray:
    """Hydraulic power the pump delivers at each settled supply: ``p_s (Q_pump - C_pump p_s)``.

    Holding a force the piston barely moves, so nearly all of it leaves as heat through the
    relief valve and the servo valve's lands (throttling).

    Parameters
    ----------
    plant : PlantParams
        The bench's plant (pump flow and leakage).
    supply : numpy.ndarray
        Settled supply pressures [Pa].

    Returns
    -------
    numpy.ndarray
        [W].
    """
    ps = np.asarray(supply, dtype=float)
    return ps * np.maximum(plant.Q_pump - plant.C_pump * ps, 0.0)


def recommendations(
    params: Params, pressures: np.ndarray, summed: np.ndarray, power: np.ndarray
) -> dict[str, Recommendation]:
    """The trade-off rules' recommended pressures on the summed error (both, always).

    Parameters
    ----------
    params : Params
        ``within``, ``power_weight`` and ``fit_points``.
    pressures : numpy.ndarray
        Swept pressures [Pa].
    summed : numpy.ndarray
        The criterion summed over the forces, per pressure.
    power : numpy.ndarray
        Hydraulic power per pressure [W].

    Returns
    -------
    dict
        ``within_best`` and ``error_power`` -> :class:`hydrocli.doe.optimum.Recommendation`.
    """
    n = params.fit_points
    return {
        "within_best": recommend_within_best(
            pressures, summed, params.within, n_eval=n, scale=1e-6, unit="MPa"
        ),
        "error_power": recommend_error_power(
            pressures, summed, power, params.power_weight, n_eval=n, scale=1e-6, unit="MPa"
        ),
    }


def _by_measure(params: Params, pressures: np.ndarray, summed: dict) -> dict[str, Any]:

    out = {}
    for m in MEASURES:
        fm = fitted_minimum(pressures, summed[m], params.degree, params.fit_points)
        jm = _judge(pressures, summed[m], fm["pressure"], params.tie_tolerance)
        out[m] = {
            "raw_best_pressure": float(pressures[int(np.argmin(summed[m]))]),
            "fitted_minimum": fm["pressure"],
            "interior": fm["interior"],
            "minimum": jm.verdict,
            "trend": jm.trend,
        }
    return out


def operating_choice(verdict: MinimumVerdict, fitted: float, raw_best: float) -> tuple[float, str]:
    """The pressure the sweep passes on to the later stages, and the rule that chose it.

    The fitted minimum when the data support it; otherwise (a spurious, displaced or edge
    minimum) the raw best swept point: a polynomial's vertex is not passed on as an optimum
    the data do not show.

    Parameters
    ----------
    verdict : hydrocli.doe.optimum.MinimumVerdict
        The chosen fit's minimum judged against the data.
    fitted : float
        That fitted minimum [Pa].
    raw_best : float
        The swept pressure with the least summed error [Pa].

    Returns
    -------
    pressure : float
        [Pa].
    rule : str
        One line: which of the two, and why.
    """

    if verdict.verdict == SUPPORTED:
        return fitted, f"the fitted minimum {fitted / 1e6:.4g} MPa (supported by the data)"
    return raw_best, (
        f"the raw best swept point {raw_best / 1e6:.4g} MPa: the fitted minimum "
        f"({fitted / 1e6:.4g} MPa) is {verdict.verdict}"
    )


def _judge(p: np.ndarray, y: np.ndarray, fitted: float, tie: float) -> MinimumVerdict:
    """The fitted minimum against the data (ties: ``tie`` x the largest summed error)."""

    return judge_minimum(p, y, fitted, tie * float(np.max(np.abs(y))), scale=1e-6, unit="MPa")


def _stable_check(rho: np.ndarray, g: Grid) -> dict:
    """Every simulated loop settles: no cell's linearisation has a pole on or outside |z| = 1."""
    bad = int(np.sum(rho >= 1.0))
    worst = float(np.nanmax(rho)) if np.isfinite(rho).any() else float("nan")
    where = ""
    if bad:
        i = np.flatnonzero(np.any(rho >= 1.0, axis=1))
        where = (
            f"; pressures {', '.join(f'{p / 1e6:.4g}' for p in g.pressures[i])} MPa are left "
            "out of the fit and the choice"
        )
    return check(
        "sweep_loops_stable",
        bad,
        0,
        "",
        "<=",
        f"{bad} of {rho.size} cells have an unstable loop on their linearisation (largest "
        f"|z| {worst:.4g}){where}",
    )


def _load_check(p_L_max: float, limit: float, top: float = float("inf")) -> dict:
    """p_L at the largest force within 2/3 of the pressure passed on (``top``: the band's)."""
    needed = p_L_max / LOAD_PRESSURE_RATIO
    short = needed > top
    return check(
        "load_pressure_within_2/3_supply",
        p_L_max,
        limit,
        "Pa",
        "<=",
        f"p_L at the largest force {p_L_max / 1e6:.3f} MPa "
        + ("is within" if p_L_max <= limit else "exceeds")
        + f" 2/3 of the pressure passed on, {limit / 1e6:.3f} MPa"
        + (
            f"; the rule asks {needed / 1e6:.3f} MPa, above the swept band's top "
            f"{top / 1e6:.4g} MPa"
            if short and p_L_max > limit
            else ""
        ),
    )


def _inside_check(pressures: np.ndarray, chosen: float, raised: bool = False) -> dict:
    """The rule's pick lies inside the swept range, by at least half a grid step.

    The pick before the 2/3 rule's floor is judged: a floor at the top of a bench-derived band
    is the design rule, not a trend that goes on beyond the range.  When the floor ``raised``
    the pick, only the top edge counts -- a pick at the bottom would be raised all the same.
    """

    lo, hi = float(pressures.min()), float(pressures.max())
    step = 0.5 * float(np.max(np.diff(pressures))) if pressures.size > 1 else 0.0
    inside = hi - chosen if raised else min(chosen - lo, hi - chosen)
    edge = "the highest" if raised or edge_of(pressures, chosen) != "low" else "the lowest"
    return check(
        "operating_pressure_inside_swept_range",
        inside,
        step,
        "Pa",
        ">=",
        f"the rule's pick, {chosen / 1e6:.4g} MPa, lies {inside / 1e6:.3g} MPa from "
        f"{edge} swept pressure ("
        + (
            "inside the range" + ("; the 2/3 rule raises it" if raised else "")
            if inside >= step
            else "at the edge: the best pressure may lie beyond the range; extend it"
        )
        + ")",
    )


def _optimum_checks(v: MinimumVerdict, degree: int, crit: str) -> list[dict]:
    """Is the optimum the data's: bracketed by higher points, and the fit's minimum near it."""
    what = f"the degree-{degree} fit's minimum of the summed {crit} ({v.verdict})"
    return [
        check(
            "optimum_bracketed_by_data",
            v.bracket,
            v.tolerance,
            UNITS[crit],
            ">=",
            f"{what}: {v.reason}"
            if v.bracket < v.tolerance
            else f"the data rise by {v.bracket:.4g} or more on both sides of their best point",
        ),
        check(
            "fitted_minimum_near_data_minimum",
            v.distance,
            v.spacing,
            "Pa",
            "<=",
            f"{what}: {v.reason}",
        ),
    ]


def _trend(y: np.ndarray) -> str:
    """``falling`` / ``rising`` if the summed error is monotonic over the pressures, else ``no``."""

    d = np.diff(y)
    if d.size and np.all(d < 0):
        return "falling"
    if d.size and np.all(d > 0):
        return "rising"
    return "no"


def _note(p_opt: float, interior: bool, raw: float, minima: list[float], trend: str) -> str:
    where = "inside the range" if interior else "at the edge of the range"
    why = ""
    if trend == "falling":
        why = (
            " The summed error falls monotonically with pressure (K_q grows with"
            " sqrt(p_s - p_L), so the fixed-gain loop gets faster and the supply limit recedes):"
            " the best pressure is the top of the range, and an interior fitted minimum is an"
            " artefact of the polynomial, not of the data."
        )
    return (
        f"Fitted optimum {p_opt / 1e6:.3f} MPa ({where}); raw best grid point {raw / 1e6:.3f} MPa;"
        f" fitted minima over the degrees span {min(minima) / 1e6:.3f}-{max(minima) / 1e6:.3f}"
        f" MPa.{why}"
    )


STAGE = Stage(
    name="pressure_sweep",
    params=Params,
    requires=REQUIRES,
    run=run,
    figures=figures,
    summary=summary_markdown,
    result_keys=RESULT_KEYS,
    report=REPORT,
)
