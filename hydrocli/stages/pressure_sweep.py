"""Stage ``pressure_sweep``: the optimal working (relief) pressure.

For each relief-valve operating pressure and each step force command the closed loop (the
manifest's controller on the nonlinear plant) is simulated from a preload; the force error is
measured three ways (IAE, mean |error| over a late window, peak error); one of them, summed over
the forces, is fitted by polynomials in the pressure, and the fitted minimum is the optimal
working pressure.  How robust that optimum is gets reported beside it: the raw best grid point,
the fitted minimum for every degree asked, whether each is interior or at an edge of the range,
and the design rule p_L(max load) <= 2/3 p_s at the optimum.

"Relief valve operating pressure" is read as the supply pressure the gauge shows with the
valve closed and the pump flow passing the relief (``pressure_is: supply``, the default), so
``A_p p_s`` is the largest force reachable at that pressure; ``pressure_is: cracking`` takes
the values as cracking settings instead (the supply then sits above them by the override).
"""

from __future__ import annotations

from functools import partial
from typing import Any, Literal

import numpy as np
from matplotlib.figure import Figure
from numpy.polynomial import Polynomial
from pydantic import Field, field_validator, model_validator

from hydrocli.doe.optimum import MinimumVerdict, judge_minimum
from hydrocli.manifest import StageConfig
from hydrocli.plant import nonlinear as nl
from hydrocli.stages.base import Dataset, StageContext, StageOutput
from hydrocli.stages.physics import pid_settings, plant_params
from hydrocli.units import Duration, Force, Pressure, Quantity

__all__ = [
    "REQUIRES",
    "Params",
    "error_measures",
    "fitted_minimum",
    "grid",
    "simulate_cells",
    "run",
    "figures",
]

#: Default grid, relative to the bench: pressures as fractions of ``bench.relief.pressure``,
#: forces as fractions of ``bench.sensor.range``.
# TODO(issue 13): derive the band from the bench (lowest pressure that reaches the max load
# up to the relief valve's rating).
DEFAULT_PRESSURE_BAND = (0.7, 1.05)
DEFAULT_PRESSURE_POINTS = 11
DEFAULT_FORCE_FRACTIONS = tuple(k / 10 for k in range(1, 11))
MEASURES = ("iae", "late_mean_abs", "peak")
UNITS = {"iae": "N*s", "late_mean_abs": "N", "peak": "N"}
LOAD_PRESSURE_RATIO = 2.0 / 3.0

NonnegDuration = Quantity("s", nonneg=True)
NonnegForce = Quantity("N", nonneg=True)


class Params(StageConfig):
    """Manifest keys of ``stages.pressure_sweep``."""

    pressures: list[Pressure] | None = Field(
        None,
        description="relief-valve operating pressures swept (default: 11 points from 70 % to "
        "105 % of bench.relief.pressure)",
    )
    pressure_is: Literal["supply", "cracking"] = Field(
        "supply", description="pressures are the settled supply (gauge) or the cracking setting"
    )
    forces: list[Force] | None = Field(
        None,
        description="step force commands (default: 10 %, 20 %, ... 100 % of bench.sensor.range)",
    )
    preload: NonnegForce = Field(0.0, description="force held before the step")  # type: ignore[valid-type]
    preload_time: NonnegDuration = Field(  # type: ignore[valid-type]
        0.0, description="how long the preload is held before the step"
    )
    duration: Duration = Field(1.0, description="simulated time after the step")
    criterion: Literal["iae", "late_mean_abs", "peak"] = Field(
        "iae", description="error measure summed over forces and fitted"
    )
    late_window: Duration = Field(0.2, description="window at the end for late_mean_abs")
    fit_degrees: list[int] = Field([2, 3, 4], description="polynomial degrees fitted and reported")
    degree: int = Field(3, ge=1, description="degree whose minimum is the optimal pressure")
    fit_points: int = Field(2001, ge=11, description="evaluation points for the fitted minimum")
    tie_tolerance: float = Field(
        0.01,
        ge=0.0,
        lt=1.0,
        description="differences of the summed error below this fraction of its largest value "
        "are ties, not steps, when judging whether a fitted minimum is the data's (default "
        "1 %: well above a noise-free simulation's solver noise, below any step that would "
        "move the optimum)",
    )

    @field_validator("pressures", "forces")
    @classmethod
    def _non_empty(cls, v: list[float] | None) -> list[float] | None:
        if v is None:
            return v
        if not v:
            raise ValueError("the sweep grid is empty: give at least one value")
        if len(set(v)) != len(v):
            raise ValueError("contains duplicate values")
        return v

    @field_validator("fit_degrees")
    @classmethod
    def _degrees(cls, v: list[int]) -> list[int]:
        if not v or any(d < 1 for d in v):
            raise ValueError("give one or more polynomial degrees >= 1")
        return v

    @model_validator(mode="after")
    def _consistent(self) -> Params:
        n = DEFAULT_PRESSURE_POINTS if self.pressures is None else len(self.pressures)
        for key, degrees in (("degree", [self.degree]), ("fit_degrees", self.fit_degrees)):
            if max(degrees) >= n:
                raise ValueError(
                    f"{key}: a degree-{max(degrees)} fit needs at least {max(degrees) + 1} "
                    f"pressures, the grid has {n} (degree < number of points)"
                )
        if self.late_window > self.duration:
            raise ValueError(
                f"late_window ({self.late_window} s) exceeds duration ({self.duration} s)"
            )
        return self


REQUIRES: tuple[str, ...] = ()


def grid(params: Params, bench: Any) -> tuple[np.ndarray, np.ndarray]:
    """The swept pressures (sorted) and step forces: the manifest's, or the bench-relative
    defaults.

    Parameters
    ----------
    params : Params
        The stage's parameters.
    bench : Bench
        The manifest's bench (relief setting and sensor range for the defaults).

    Returns
    -------
    pressures, forces : ndarray
        [Pa] and [N].
    """
    if params.pressures is None:
        lo, hi = DEFAULT_PRESSURE_BAND
        p_r = float(bench.relief.pressure)
        pressures = np.linspace(lo * p_r, hi * p_r, DEFAULT_PRESSURE_POINTS)
    else:
        pressures = np.asarray(params.pressures, dtype=float)
    if params.forces is None:
        forces = float(bench.sensor.range) * np.asarray(DEFAULT_FORCE_FRACTIONS)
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
def run(params: Params, ctx: StageContext) -> StageOutput:
    """Simulate the grid, measure the errors, fit the summed error, report the optimum.

    Parameters
    ----------
    params : Params
        The stage's manifest keys (pressures [Pa], forces [N], durations [s], fit degrees).
    ctx : hydrocli.stages.base.StageContext
        Bench and controller of the closed loop; ``ctx.inputs`` may hold sizing's cylinder;
        ``ctx.executor`` runs the batches of cells.

    Returns
    -------
    hydrocli.stages.base.StageOutput
        The grid (pressures [Pa], forces [N]), each cell's step response [N], the error
        measures per cell and summed per pressure; ``results`` with the fitted optimum
        pressure [Pa] per measure and degree, and a note on where the minimum lies.
    """
    plant = plant_params(ctx.bench, ctx.inputs)  # a cylinder left to sizing comes from it
    ctrl = pid_settings(ctx.controller)
    ts = float(ctrl.sample_time)
    pressures, forces = grid(params, ctx.bench)
    n_pre = int(round(params.preload_time / ts))
    n_step = max(2, int(round(params.duration / ts)))
    ref = _reference(params, forces, n_pre, n_step)
    if params.pressure_is == "supply":
        cracking = nl.cracking_for_supply(plant, pressures)
    else:
        cracking = pressures.copy()
    supply = nl.settled_supply_pressure(plant, cracking)
    f_max = nl.max_force(plant, cracking)
    noise = float(ctx.bench.sensor.noise)
    rng = ctx.rng("noise")

    nP, nF = pressures.size, forces.size
    n = ref.shape[1]
    # one row per (pressure, force) cell: cracking setting, force, then any sensor noise --
    # drawn here, before batching, so the result cannot depend on the executor
    rows = np.empty((nP * nF, 2 + (n if noise > 0 else 0)))
    rows[:, 0] = np.repeat(cracking, nF)
    rows[:, 1] = np.tile(forces, nP)
    if noise > 0:
        rows[:, 2:] = rng.normal(0.0, noise, (nP * nF, n))
    batch = partial(
        simulate_cells,
        plant=plant,
        controller=ctrl,
        n_pre=n_pre,
        n=n,
        preload=float(params.preload),
    )
    with ctx.progress("pressure sweep", nP * nF) as task:
        parts = ctx.executor.map_batches(batch, rows, batch_size=nF, progress=task)
    resp = np.concatenate(parts).reshape(nP, nF, n)
    after = resp[:, :, n_pre:]
    errors = {m: np.empty((nP, nF)) for m in MEASURES}
    for j, f in enumerate(forces):
        for m, v in error_measures(after[:, j], f, ts, params.late_window).items():
            errors[m][:, j] = v
    unreachable = np.abs(forces)[None, :] > f_max[:, None]
    summed = {m: errors[m].sum(axis=1) for m in MEASURES}
    return _output(
        params,
        plant.A_p,
        pressures,
        cracking,
        supply,
        f_max,
        forces,
        ref,
        resp,
        errors,
        unreachable,
        summed,
        ts,
    )


def _output(
    params,
    A_p,
    pressures,
    cracking,
    supply,
    f_max,
    forces,
    ref,
    resp,
    errors,
    unreachable,
    summed,
    ts,
) -> StageOutput:
    crit = params.criterion
    y = summed[crit]
    degrees = sorted({*params.fit_degrees, params.degree})
    fits = {d: fitted_minimum(pressures, y, d, params.fit_points) for d in degrees}
    chosen = fits[params.degree]
    p_opt = chosen["pressure"]
    raw_best = int(np.argmin(y))
    p_L_max = float(np.max(np.abs(forces)) / A_p)
    limit = LOAD_PRESSURE_RATIO * p_opt
    grid = np.linspace(pressures.min(), pressures.max(), 201)
    ds: dict[str, Dataset] = {
        "pressures": Dataset(
            pressures,
            "Pa",
            "relief operating pressures swept (settled supply)"
            if params.pressure_is == "supply"
            else "relief cracking settings",
        ),
        "cracking_pressures": Dataset(cracking, "Pa", "relief cracking setting simulated"),
        "supply_pressures": Dataset(supply, "Pa", "settled supply pressure, valve closed"),
        "max_force": Dataset(f_max, "N", "A_p * settled supply pressure: largest static force"),
        "forces": Dataset(forces, "N", "step force commands"),
        "unreachable": Dataset(
            unreachable.astype(np.uint8),
            "",
            "1 where the command exceeds A_p p_s (pressure x force)",
        ),
        "summed_error": Dataset(y, UNITS[crit], f"{crit} summed over forces, per pressure"),
        "response/t": Dataset(np.arange(ref.shape[1]) * ts, "s", "time (step at preload_time)"),
        "response/force": Dataset(resp, "N", "cylinder force A_p (p1 - p2), pressure x force x t"),
        "fit/pressure": Dataset(grid, "Pa", "pressures where the fitted curves are evaluated"),
    }
    for m in MEASURES:
        ds[f"error/{m}"] = Dataset(errors[m], UNITS[m], f"{m} per pressure x force")
        ds[f"summed/{m}"] = Dataset(summed[m], UNITS[m], f"{m} summed over forces")
    for d, fit in fits.items():
        poly = Polynomial(fit["coefficients"], domain=fit["domain"])
        ds[f"fit/degree_{d}"] = Dataset(poly(grid), UNITS[crit], f"degree-{d} fit of summed error")
    minima = [f["pressure"] for f in fits.values()]
    judged = {d: _judge(pressures, y, f["pressure"], params.tie_tolerance) for d, f in fits.items()}
    verdict = judged[params.degree]
    by_measure = {}
    for m in MEASURES:
        fm = fitted_minimum(pressures, summed[m], params.degree, params.fit_points)
        jm = _judge(pressures, summed[m], fm["pressure"], params.tie_tolerance)
        by_measure[m] = {
            "raw_best_pressure": float(pressures[int(np.argmin(summed[m]))]),
            "fitted_minimum": fm["pressure"],
            "interior": fm["interior"],
            "minimum": jm.verdict,
            "trend": jm.trend,
        }
    checks = [_load_check(p_L_max, limit), *_optimum_checks(verdict, params.degree, crit)]
    results = {
        "criterion": crit,
        "degree": params.degree,
        "optimal_pressure": p_opt,
        "optimal_pressure_interior": chosen["interior"],
        "raw_best_pressure": float(pressures[raw_best]),
        "raw_best_at_edge": bool(raw_best in (0, pressures.size - 1)),
        "fits": {
            str(d): {
                **{k: f[k] for k in ("pressure", "value", "interior", "r2")},
                "minimum": judged[d].verdict,
            }
            for d, f in fits.items()
        },
        "optimum_verdict": verdict.as_dict(),
        "fitted_minimum_spread": float(max(minima) - min(minima)),
        "by_measure": by_measure,
        "monotonic": _trend(y),
        "summed_error": {m: [float(v) for v in summed[m]] for m in MEASURES},
        "error_units": UNITS,
        "unreachable": [
            [float(pressures[i]), float(forces[j])]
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
        "checks_failed": [c["name"] for c in checks if not c["passed"]],
        "note": _note(p_opt, chosen["interior"], pressures[raw_best], minima, _trend(y))
        + f" Fitted minimum {verdict.verdict}: {verdict.reason}.",
    }
    return StageOutput(ds, results)


def _judge(p: np.ndarray, y: np.ndarray, fitted: float, tie: float) -> MinimumVerdict:
    """The fitted minimum against the data (ties: ``tie`` x the largest summed error)."""
    return judge_minimum(p, y, fitted, tie * float(np.max(np.abs(y))), scale=1e-6, unit="MPa")


def _check(name: str, value: float, limit: float, unit: str, kind: str, message: str) -> dict:
    """One check in the shared layout (docs: CHECKS_CONVENTION; kind '<=' or '>=')."""
    margin = limit - value if kind == "<=" else value - limit
    passed = bool(np.isfinite(value) and margin >= 0)
    return {
        "name": name,
        "value": float(value),
        "limit": float(limit),
        "unit": unit,
        "kind": kind,
        "margin": float(margin),
        "passed": passed,
        "message": message,
    }


def _load_check(p_L_max: float, limit: float) -> dict:
    return _check(
        "load_pressure_within_2/3_supply",
        p_L_max,
        limit,
        "Pa",
        "<=",
        f"p_L at the largest force {p_L_max / 1e6:.3f} MPa "
        + ("is within" if p_L_max <= limit else "exceeds")
        + f" 2/3 of the optimum, {limit / 1e6:.3f} MPa",
    )


def _optimum_checks(v: MinimumVerdict, degree: int, crit: str) -> list[dict]:
    """Is the optimum the data's: bracketed by higher points, and the fit's minimum near it."""
    what = f"the degree-{degree} fit's minimum of the summed {crit} ({v.verdict})"
    return [
        _check(
            "optimum_bracketed_by_data",
            v.bracket,
            v.tolerance,
            "",
            ">=",
            f"{what}: {v.reason}"
            if v.bracket < v.tolerance
            else f"the data rise by {v.bracket:.4g} or more on both sides of their best point",
        ),
        _check(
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


# --------------------------------------------------------------------------- figures
def figures(artefact: Any) -> dict[str, Figure]:
    """Error surface, summed-error fit, step responses at three pressures.

    Parameters
    ----------
    artefact : hydrocli.artefacts.Artefact
        The pressure-sweep stage's artefact.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        Figure name -> figure (pressure in MPa, force in N, time in s).
    """
    return {
        "error_surface": _surface(artefact),
        "error_fit": _fit(artefact),
        "step_responses": _steps(artefact),
    }


def _surface(art: Any) -> Figure:
    crit = art.results["criterion"]
    P, F = art["pressures"] / 1e6, art["forces"] / 1e3
    E = art[f"error/{crit}"]
    fig = Figure(figsize=(7, 5))
    ax = fig.add_subplot(projection="3d")
    if P.size > 1 and F.size > 1:
        PP, FF = np.meshgrid(P, F, indexing="ij")
        ax.plot_surface(PP, FF, E, cmap="viridis", edgecolor="k", linewidth=0.2)
    else:
        ax.scatter(np.repeat(P, F.size), np.tile(F, P.size), E.ravel())
    bad = art["unreachable"].astype(bool)
    if bad.any():
        i, j = np.nonzero(bad)
        ax.scatter(P[i], F[j], E[i, j], color="red", s=30, label="unreachable (F > A_p p_s)")
        ax.legend(loc="upper right")
    ax.set_xlabel("relief pressure [MPa]")
    ax.set_ylabel("force command [kN]")
    ax.set_zlabel(f"{crit} [{art.units.get(f'error/{crit}', '')}]")
    ax.set_title("Force error over pressure and command")
    return fig


def _fit(art: Any) -> Figure:
    r = art.results
    fig = Figure(figsize=(7, 4.5))
    ax = fig.add_subplot()
    P = art["pressures"] / 1e6
    ax.plot(P, art["summed_error"], "ko", label="simulated (sum over forces)")
    grid = art["fit/pressure"] / 1e6
    for d, fit in sorted(r["fits"].items(), key=lambda kv: int(kv[0])):
        style = "-" if int(d) == r["degree"] else "--"
        ax.plot(
            grid,
            art[f"fit/degree_{d}"],
            style,
            label=f"degree {d}: min {fit['pressure'] / 1e6:.3f} MPa"
            + (
                f" ({fit['minimum']})" if "minimum" in fit else "" if fit["interior"] else " (edge)"
            ),
        )
    ax.axvline(r["optimal_pressure"] / 1e6, color="C3", lw=1, label="optimum")
    ax.set_xlabel("relief pressure [MPa]")
    ax.set_ylabel(f"summed {r['criterion']} [{r['error_units'][r['criterion']]}]")
    ax.set_title("Summed error and polynomial fits")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def _steps(art: Any) -> Figure:
    P = art["pressures"]
    t = art["response/t"]
    resp = art["response/force"]
    forces = art["forces"]
    p_opt = art.results["optimal_pressure"]
    picks = sorted({0, int(np.argmin(np.abs(P - p_opt))), P.size - 1})
    fig = Figure(figsize=(9, 3.6))
    axes = fig.subplots(1, len(picks), sharey=True, squeeze=False)[0]
    for ax, i in zip(axes, picks, strict=True):
        for j, f in enumerate(forces):
            ax.plot(t, resp[i, j] / 1e3, lw=1, color=f"C{j % 10}")
            ax.axhline(f / 1e3, color=f"C{j % 10}", lw=0.5, ls=":")
        tags = [n for n, k in (("lowest", 0), ("highest", P.size - 1)) if k == i]
        if i == int(np.argmin(np.abs(P - p_opt))):
            tags.append("optimum")
        ax.set_title(f"{P[i] / 1e6:.3f} MPa ({', '.join(tags)})")
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("force [kN]")
    fig.suptitle("Step responses at the lowest, optimal and highest pressure")
    fig.tight_layout()
    return fig
