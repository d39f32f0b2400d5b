"""The steps of a simulated orthogonal test, each checked.

1. :func:`nominal_model` -- the bench's physics linearised into Eq. 12, with the spool lag when
   the bench has one; :func:`nominal_check` compares its closed-loop step with the nonlinear
   plant's on a small step (check ``nominal_matches_plant``).
2. :func:`stable_spread` -- every run's closed loop (poles of the sampled loop) before any
   simulation; unstable runs are refused, or the spread of the ``scale`` factors shrunk (in
   log) until every run -- of the design and of the robustness assignments -- is stable.
3. :func:`simulate` -- each distinct level combination once, and the central differences of
   the local sensitivities, through the injected executor.
4. :func:`robustness` -- the range analysis repeated under the other factor-to-column
   assignments (check ``ranking_robust``); :func:`sensitivity` -- d response / d ln p at
   nominal beside R (check ``sensitivity_agrees``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from hydrocli.control.closed_loop import step_response
from hydrocli.control.pid import PID
from hydrocli.doe import arrays
from hydrocli.doe import responses as simulation
from hydrocli.doe import robustness as perm
from hydrocli.errors import InputError
from hydrocli.ident.identifiability import CORRELATION_LIMIT, acting_as_one, correlation
from hydrocli.outputs import check
from hydrocli.plant import nonlinear as nl
from hydrocli.plant.linear import LinearModel, from_physical
from hydrocli.plant.params import PlantParams
from hydrocli.stages.base import Dataset, StageContext
from hydrocli.stages.orthogonal.params import UNITS, Params
from hydrocli.stages.orthogonal.ranking import select_factors, selection_key
from hydrocli.stages.physics import pid_settings, plant_params

__all__ = [
    "Design",
    "make_design",
    "models_for",
    "nominal_model",
    "nominal_check",
    "level_values",
    "stable_spread",
    "simulate",
    "take",
    "robustness",
    "sensitivity",
    "run_datasets",
]

#: Spread factors tried, largest first, when runs are unstable (``on_unstable: shrink``).
SPREADS = (1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1)


@dataclass(frozen=True)
class Design:
    """The array, the factors' columns and the robustness assignments.

    Attributes
    ----------
    array : hydrocli.doe.arrays.Array
        The orthogonal array used.
    names : list of str
        Factor names (column order of ``levels``).
    columns : list of int
        Zero-based array column of each factor in the design used.
    assignments : list of list of int
        Factor -> column assignments for the robustness analysis (``columns`` first).
    rows : numpy.ndarray
        ``(distinct, factors)`` zero-based level combinations every assignment needs.
    """

    array: arrays.Array
    names: list[str]
    columns: list[int]
    assignments: list[list[int]]
    rows: np.ndarray

    @property
    def levels(self) -> np.ndarray:
        """``(runs, factors)`` zero-based levels of the design used."""
        return self.array.table[:, self.columns]

    def index(self, levels: np.ndarray) -> np.ndarray:
        """Position in :attr:`rows` of each row of ``levels`` (``(runs, factors)``)."""
        where = {tuple(int(v) for v in r): i for i, r in enumerate(self.rows)}
        return np.array([where[tuple(int(v) for v in r)] for r in levels], dtype=np.int64)


def make_design(params: Params, ctx: StageContext) -> Design:
    """The design used and up to ``params.permutations`` assignments of it (seeded by ctx)."""
    counts = [f.count for f in params.factors.values()]
    arr = arrays.smallest_fitting(counts) if params.array == "auto" else arrays.get(params.array)
    columns = arrays.assign(arr, counts)
    assert columns is not None  # checked by the Params validator
    chosen = perm.assignments(arr, counts, columns, params.permutations, ctx.rng("assignments"))
    return Design(arr, list(params.factors), columns, chosen, perm.union_rows(arr.table, chosen))


# --------------------------------------------------------------------------- nominal model
def nominal_model(ctx: StageContext) -> tuple[LinearModel, PlantParams]:
    """The bench's plant and its Eq. 12 linearisation, spool lag included when it has one.

    Linearised at the settled supply pressure of the relief setting and p_L = 0: the state the
    nonlinear simulator starts from.
    """
    plant = plant_params(ctx.bench, ctx.inputs)
    return from_physical(plant, valve_lag=True), plant


def nominal_check(
    nominal: LinearModel, plant: PlantParams, params: Params, ctx: StageContext
) -> tuple[dict[str, Dataset], dict[str, Any], dict[str, Any]]:
    """Closed-loop step of the nominal linear model against the nonlinear plant's: the datasets
    ``nominal_check/*`` [s, N], check ``nominal_matches_plant`` [% of the step] and its details.
    """
    force = params.check_force or 0.005 * float(ctx.bench.sensor.range)
    pid = PID.from_settings(ctx.controller)
    n = int(round(params.duration / pid.sample_time)) + 1
    sim = nl.simulate_closed_loop(plant, pid_settings(ctx.controller), np.full(n, force))
    f_nl = np.asarray(sim.force[0], dtype=float)

    def linear(model: LinearModel) -> np.ndarray:
        out = step_response(model, pid, amplitude=force * plant.K_fF, duration=params.duration)
        return np.asarray(out["y"], dtype=float)[:n] / plant.K_fF

    f_lin, f_pure = linear(nominal), linear(nominal.with_(tau_v=0.0))
    err = 100.0 * float(np.max(np.abs(f_lin - f_nl))) / force
    err_pure = 100.0 * float(np.max(np.abs(f_pure - f_nl))) / force
    ov = {
        k: 100.0 * (float(np.max(v)) - force) / force
        for k, v in (("nonlinear", f_nl), ("linear", f_lin), ("linear_without_lag", f_pure))
    }
    lag = f"spool lag {nominal.tau_v * 1e3:g} ms included" if nominal.tau_v > 0 else "no lag"
    c = check(
        "nominal_matches_plant",
        err,
        params.nominal_tolerance,
        "%",
        "<=",
        f"nominal linear model ({lag}) and nonlinear plant differ by at most {err:.2f} % of "
        f"a {force:g} N closed-loop step (overshoot {ov['linear']:.1f} % vs "
        f"{ov['nonlinear']:.1f} %); tolerance {params.nominal_tolerance:g} %",
    )
    t = np.arange(n) * pid.sample_time
    ds = {
        "nominal_check/t": Dataset(t, "s", "time of the nominal-model check"),
        "nominal_check/nonlinear": Dataset(f_nl, "N", "nonlinear plant, closed-loop step"),
        "nominal_check/linear": Dataset(f_lin, "N", "nominal linear model, same step"),
        "nominal_check/linear_without_lag": Dataset(
            f_pure, "N", "nominal linear model without the spool lag (Eq. 12 as printed)"
        ),
    }
    info = {
        "force": force,
        "max_difference": err,
        "max_difference_without_lag": err_pure,
        "overshoot": ov,
        "valve_time_constant": nominal.tau_v,
    }
    return ds, c, info


# --------------------------------------------------------------------------- levels
def level_values(params: Params, nominal: LinearModel, spread: float = 1.0) -> dict[str, list]:
    """SI value of each level of each factor (see ``UNITS``).

    ``scale`` multipliers ``s`` become ``s ** spread`` times the nominal value (the spread shrunk
    in log); absolute ``levels`` are kept as given.
    """
    base = nominal.as_dict()
    return {
        name: [float(v) for v in f.levels]
        if f.levels is not None
        else [float(s**spread) * base[name] for s in f.scale or []]
        for name, f in params.factors.items()
    }


def models_for(
    rows: np.ndarray, names: list[str], values: dict[str, list], nominal: LinearModel
) -> tuple[np.ndarray, list[LinearModel]]:
    """The ``(runs, factors)`` factor values (SI) and the models of level combinations ``rows``."""
    X = np.array([[values[f][lv] for f, lv in zip(names, row, strict=True)] for row in rows])
    models = [nominal.with_(**dict(zip(names, map(float, x), strict=True))) for x in X]
    return X, models


def stable_spread(
    params: Params, design: Design, nominal: LinearModel, ctx: StageContext
) -> tuple[float, dict[str, Any]]:
    """The largest spread (of :data:`SPREADS`) at which every run's closed loop is stable, and how
    it was found (``used``, ``unstable_as_requested`` as 1-based runs, ``reason``, ...).

    An :class:`~hydrocli.errors.InputError` naming the runs and their levels when
    ``on_unstable: refuse`` meets an unstable run, or no spread makes every run stable (the
    nominal loop itself, or absolute levels, are unstable).
    """
    design_rows = design.index(design.levels)
    unstable_first: list[int] = []
    likely: list[int] = []  # the runs unstable at the spread before: looked at first
    for spread in SPREADS:
        X, models = models_for(
            design.rows, design.names, level_values(params, nominal, spread), nominal
        )
        if likely and spread != SPREADS[-1]:
            # one run still unstable is enough to go on to a smaller spread: the radii of
            # all runs are computed only where they are used (the spread chosen, the last)
            k = simulation.first_unstable([models[i] for i in likely], ctx.controller)
            if k is not None:
                likely.insert(0, likely.pop(k))
                continue
        rho = simulation.radii(models, ctx.controller)
        likely = [i for i, r in enumerate(rho) if r >= 1]
        if spread == SPREADS[0]:
            unstable_first = [i + 1 for i, r in enumerate(rho[design_rows]) if r >= 1]
            if (rho >= 1).any() and params.on_unstable == "refuse":
                raise InputError(_unstable_message(design, X, rho, "refused"))
        if (rho < 1).all():
            reason = (
                "every run stable as requested"
                if spread == 1.0
                else f"runs {_runs(unstable_first)} (or runs of other column assignments) "
                f"unstable at the requested levels: the spread of the 'scale' factors shrunk "
                f"to {spread:g} of the requested (in log), the largest at which every run of "
                f"the {len(design.assignments)} column assignments is stable"
            )
            return spread, {
                "requested": 1.0,
                "used": spread,
                "unstable_as_requested": unstable_first,
                "largest_pole_radius": float(rho.max()),
                "reason": reason,
            }
        if not any(f.scale is not None for f in params.factors.values()):
            break
    raise InputError(_unstable_message(design, X, rho, "no spread helps"))


def _runs(runs: list[int]) -> str:
    return ", ".join(map(str, runs)) if runs else "none of the design's"


def _unstable_message(design: Design, X: np.ndarray, rho: np.ndarray, why: str) -> str:

    rows = design.index(design.levels)
    bad = [(i + 1, k) for i, k in enumerate(rows) if rho[k] >= 1]
    if not bad:  # only rows of other assignments
        k = int(np.argmax(rho))
        where = "a run of another column assignment"
    else:
        run, k = bad[0]
        where = f"run {run}" + (f" (and {len(bad) - 1} more)" if len(bad) > 1 else "")
    levels = ", ".join(
        f"{n}={x:.4g}{(' ' + UNITS[n]) if UNITS[n] else ''}"
        for n, x in zip(design.names, X[k], strict=True)
    )
    tail = (
        "set on_unstable: shrink, narrow the levels, or retune the controller"
        if why == "refused"
        else "narrow the absolute levels or retune the controller (kp, ki, kd) so the nominal "
        "loop is stable"
    )
    return (
        f"stages.orthogonal: {where} has an unstable closed loop with the study's PID "
        f"(largest pole |z| = {rho[k]:.4f}) at {levels}; {tail}"
    )


# --------------------------------------------------------------------------- simulation
def simulate(models: list[LinearModel], params: Params, ctx: StageContext) -> simulation.Runs:
    """Closed-loop step of every model, in batches through ``ctx.executor``."""
    batch = partial(
        simulation.simulate,
        controller=ctx.controller,
        amplitude=params.amplitude,
        duration=params.duration,
    )
    with ctx.progress("orthogonal runs", len(models)) as task:
        parts = ctx.executor.map_batches(batch, models, progress=task)
    return simulation.concat(parts)


def take(runs: simulation.Runs, idx: np.ndarray | slice) -> simulation.Runs:
    """The runs at ``idx``."""
    return simulation.Runs(
        runs.t,
        runs.y[idx],
        runs.u[idx],
        {k: v[idx] for k, v in runs.values.items()},
        runs.flags[idx],
        runs.pole_radius[idx],
    )


def run_datasets(sim: simulation.Runs, amplitude: float) -> dict[str, Dataset]:
    """Responses, flags, pole radii and step responses [V] of the design's runs."""
    ds = {
        f"runs/{k}": Dataset(v, simulation.RESPONSES[k], f"{k} of each run (NaN: undefined)")
        for k, v in sim.values.items()
    }
    ds["runs/flags"] = Dataset(sim.flags, "", "bit mask: 1 unstable, 2 not settled, 4 saturated")
    ds["runs/pole_radius"] = Dataset(sim.pole_radius, "", "largest |z| of the linear loop")
    ds["step/t"] = Dataset(sim.t, "s", "time axis of the step responses")
    ds["step/y"] = Dataset(sim.y, "V", "sensor output per run (rows) for the reference step")
    ds["step/u"] = Dataset(sim.u, "V", "controller output per run")
    ds["step/r"] = Dataset(float(amplitude), "V", "reference step")
    return ds


# --------------------------------------------------------------------------- cross-checks
def robustness(
    design: Design, y_rows: np.ndarray, params: Params, selected: list[str]
) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """The ranking under every assignment of ``design`` and check ``ranking_robust`` [% of the
    assignments giving the same selection]; no check when the array offers a single assignment.
    """
    if len(design.assignments) < 2:
        return {"skipped": "the array offers a single factor-to-column assignment"}, None
    lookup = {tuple(int(v) for v in r): float(y) for r, y in zip(design.rows, y_rows, strict=True)}
    rob = perm.ranking_robustness(
        design.array.table,
        design.assignments,
        lookup.__getitem__,
        design.names,
        params.goal,
        lambda ranking: select_factors(ranking, params.select, params.distinct)[0],
        lambda s: selection_key(s, params.distinct),
    )
    same = 100.0 * rob.same
    limit = 100.0 * params.robust_fraction
    gain = " (any one gain-only parameter standing for the others)" if params.distinct else ""
    c = check(
        "ranking_robust",
        same,
        limit,
        "%",
        ">=",
        f"the selection {' + '.join(selected)}{gain} comes out of {same:.0f} % of the "
        f"{rob.assignments} factor-to-column assignments of {design.array.name} "
        f"(threshold {limit:g} %)",
    )
    summary = {
        "array": design.array.name,
        "assignments": rob.assignments,
        "same": rob.same,
        "threshold": params.robust_fraction,
        "in_selection": rob.in_selection,
        "first": rob.first,
        "selections": rob.selections,
    }
    return summary, c


def sensitivity(
    runs: simulation.Runs,
    names: list[str],
    values: dict[str, list],
    params: Params,
    res: dict[str, Any],
) -> tuple[dict[str, Any], list[str], dict[str, Any] | None]:
    """Local sensitivities d response / d ln p at nominal, the ranking by |S| and check
    ``sensitivity_agrees`` [% of the range selection also selected by |S|].

    No check when a derivative is undefined (an unstable or unsettled perturbed run).
    ``predicted_R`` is the R a sensitivity predicts, |S| ln(max level / min level).
    """
    S = simulation.sensitivities(runs, params.sensitivity_step)
    resp = res["rank_by"]
    s = S[resp]
    order = sorted(range(len(names)), key=lambda j: (-abs(s[j]) if np.isfinite(s[j]) else 1, j))
    ranking = [names[j] for j in order]
    span = {f: float(np.log(max(values[f]) / min(values[f]))) for f in names}
    table = {
        "step": params.sensitivity_step,
        "per_response": {
            k: {f: (float(v[j]) if np.isfinite(v[j]) else None) for j, f in enumerate(names)}
            for k, v in S.items()
        },
        "ranking": ranking,
        "predicted_R": {
            f: (abs(float(s[j])) * span[f] if np.isfinite(s[j]) else None)
            for j, f in enumerate(names)
        },
    }
    # the step responses' sensitivities as time series: factors whose columns are parallel
    # move the response the same way, so no ranking can tell which of them to identify
    Y = (runs.y[0::2] - runs.y[1::2]).T / (2.0 * params.sensitivity_step)
    C = correlation(np.nan_to_num(Y))
    table["acting_as_one"] = acting_as_one(names, C, CORRELATION_LIMIT)
    table["correlation"] = [[float(c) for c in row] for row in C]
    if not np.isfinite(s).all():
        return table, ranking, None
    by_s = select_factors(ranking, params.select, params.distinct)[0]
    a, b = selection_key(res["selected"], params.distinct), selection_key(by_s, params.distinct)
    agree = 100.0 * len(a & b) / max(len(a), 1)
    table["selected"] = by_s
    c = check(
        "sensitivity_agrees",
        agree,
        100.0,
        "%",
        ">=",
        f"top {params.select} by R ({', '.join(res['selected'])}) and by local sensitivity "
        f"|d {resp}/d ln p| at nominal ({', '.join(by_s)}) share {agree:.0f} %",
    )
    return table, ranking, c
