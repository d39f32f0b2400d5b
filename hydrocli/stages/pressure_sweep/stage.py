"""The ``pressure_sweep`` stage's output assembly and its :class:`~hydrocli.stages.base.Stage`;
what it does and what it writes: :mod:`hydrocli.stages.pressure_sweep`.  The sweep itself is in
:mod:`.sweep`, the fits and the choice of pressure in :mod:`.choice`, the checks in
:mod:`.checks`."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.polynomial import Polynomial

from hydrocli.doe.optimum import MinimumVerdict
from hydrocli.errors import InputError
from hydrocli.outputs import checks_failed
from hydrocli.plant.context import at_relief, at_supply
from hydrocli.plant.params import PlantParams
from hydrocli.stages.base import Dataset, Stage, StageContext, StageOutput
from hydrocli.stages.physics import plant_params, rating_check, record_controller
from hydrocli.stages.pressure_sweep import checks, choice, sweep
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
from hydrocli.stages.pressure_sweep.sweep import Grid

__all__ = ["STAGE", "REQUIRES", "Params", "run", "figures", "summary_markdown"]


def run(params: Params, ctx: StageContext) -> StageOutput:
    """Simulate the grid, measure the errors, fit the summed error, choose the pressure.

    An :class:`~hydrocli.errors.InputError` when the default band is empty (no settable
    pressure reaches the max load) or too few pressures have a stable loop to fit.
    """
    plant = plant_params(ctx.bench, ctx.inputs)  # a cylinder left to sizing comes from it
    g = sweep.make_grid(params, ctx, plant)
    rho = sweep.loop_radii(plant, g, ctx.controller)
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
    resp = sweep.simulate(params, ctx, plant, g)
    out = _output(params, plant, g, resp, sweep.errors(params, g, resp), stable)
    out.datasets["loop_radius"] = Dataset(
        rho, "", "largest closed-loop pole |z| on the cell's linearisation (>= 1: unstable)"
    )
    out.results["checks"] += [
        checks.stable_check(rho, g),
        rating_check(ctx.bench, float(g.cracking.max()), "the highest swept relief setting"),
    ]
    out.results["checks_failed"] = checks_failed(out.results["checks"])
    out.results["unstable_pressures"] = [float(p) for p in g.pressures[~stable]]
    return record_controller(out, ctx)


def _unreachable(g: Grid) -> np.ndarray:
    """``(pressures, forces)``: True where the command exceeds ``A_p p_s``."""
    return np.abs(g.forces)[None, :] > g.max_force[:, None]


def _datasets(params: Params, g: Grid, resp: np.ndarray, errors: dict) -> dict[str, Dataset]:
    """The grid, every cell's response and error measures, and the summed criterion."""
    crit = params.criterion
    unreachable = _unreachable(g)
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
    pressures = g.pressures[stable]
    summed = {m: errors[m][stable].sum(axis=1) for m in MEASURES}
    degrees = sorted({*params.fit_degrees, params.degree})
    fits = {
        d: choice.fitted_minimum(pressures, summed[crit], d, params.fit_points) for d in degrees
    }
    ds = _datasets(params, g, resp, errors)
    fine = np.linspace(pressures.min(), pressures.max(), 201)
    ds["fit/pressure"] = Dataset(fine, "Pa", "pressures where the fitted curves are evaluated")
    for d, fit in fits.items():
        poly = Polynomial(fit["coefficients"], domain=fit["domain"])
        ds[f"fit/degree_{d}"] = Dataset(poly(fine), UNITS[crit], f"degree-{d} fit of summed error")
    power = choice.hydraulic_power(plant, g.supply)
    ds["hydraulic_power"] = Dataset(power, "W", "p_s x the pump's delivery at p_s, per pressure")
    return StageOutput(ds, _results(params, plant, g, stable, summed, fits, power[stable], errors))


def _results(
    params: Params,
    plant: PlantParams,
    g: Grid,
    stable: Any,
    summed: dict,
    fits: dict[int, dict[str, Any]],
    power: np.ndarray,
    errors: dict,
) -> dict[str, Any]:
    """The fits and their verdicts, every rule's pressure, the one passed on, and the checks."""
    crit = params.criterion
    pressures, forces = g.pressures[stable], g.forces
    y = summed[crit]
    chosen = fits[params.degree]
    p_opt = chosen["pressure"]
    raw_best = int(np.argmin(y))
    p_L_max = float(np.max(np.abs(forces)) / plant.A_p)
    minima = [f["pressure"] for f in fits.values()]
    tie = params.tie_tolerance
    judged = {d: choice.judge(pressures, y, f["pressure"], tie) for d, f in fits.items()}
    verdict = judged[params.degree]
    op_pressure, rule, chosen_by = choice.choose(
        params, pressures, y, power, verdict, p_opt, p_L_max
    )
    pick = chosen_by["rule_pressure"]
    limit = LOAD_PRESSURE_RATIO * op_pressure
    op = (at_supply if params.pressure_is == "supply" else at_relief)(
        plant, op_pressure, "pressure_sweep", rule
    )
    found = _checks(params, verdict, pressures, p_L_max, pick, op_pressure)
    at_op = float(np.interp(op_pressure, pressures, power))
    return {
        **chosen_by,
        "hydraulic_power": {
            "at_recommended": at_op,
            "at_highest": float(power[-1]),
            "saved": float(power[-1] - at_op),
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
        "by_measure": choice.by_measure(params, pressures, summed),
        "monotonic": choice.trend(y),
        "summed_error": {m: [float(v) for v in errors[m].sum(axis=1)] for m in MEASURES},
        "error_units": UNITS,
        "unreachable": [
            [float(g.pressures[i]), float(forces[j])]
            for i, j in zip(*np.nonzero(_unreachable(g)), strict=True)
        ],
        "load_pressure_check": {
            "max_force": float(np.max(np.abs(forces))),
            "p_L_max": p_L_max,
            "limit": limit,
            "ratio": LOAD_PRESSURE_RATIO,
            "passed": bool(p_L_max <= limit),
            "supply_needed": p_L_max / LOAD_PRESSURE_RATIO,
        },
        "checks": found,
        "checks_failed": checks_failed(found),
        "note": choice.note(p_opt, chosen["interior"], pressures[raw_best], minima, choice.trend(y))
        + f" Fitted minimum {verdict.verdict}: {verdict.reason}. Passed on: {rule}.",
    }


def _checks(
    params: Params,
    verdict: MinimumVerdict,
    pressures: np.ndarray,
    p_L_max: float,
    pick: float,
    op_pressure: float,
) -> list[dict]:
    """The 2/3 load rule at the pressure passed on, the optimum's checks (under the
    fitted-minimum rule) and the rule's pick inside the swept range."""
    return [
        checks.load_check(p_L_max, LOAD_PRESSURE_RATIO * op_pressure, float(pressures.max())),
        *(
            checks.optimum_checks(verdict, params.degree, params.criterion)
            if params.recommend == "fitted_minimum"
            else []
        ),
        checks.inside_check(pressures, pick, raised=op_pressure > pick),
    ]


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
