"""The ``orthogonal`` stage's computation and its :class:`~hydrocli.stages.base.Stage`; what it does
and what it writes: :mod:`hydrocli.stages.orthogonal`."""

from __future__ import annotations

import warnings
from typing import Any

from hydrocli.doe import responses as simulation
from hydrocli.errors import HydroWarning
from hydrocli.ident.identifiability import CORRELATION_LIMIT
from hydrocli.outputs import check
from hydrocli.stages.base import Stage, StageContext, StageOutput
from hydrocli.stages.orthogonal import steps
from hydrocli.stages.orthogonal.figures import figures
from hydrocli.stages.orthogonal.params import (
    DEFAULT_FACTORS,
    DEFAULT_SCALE,
    GAIN_GROUP,
    REQUIRES,
    UNITS,
    Factor,
    Params,
)
from hydrocli.stages.orthogonal.ranking import (
    analyse,
    analyse_table,
    conclude,
    design_datasets,
    effect_check,
    select_factors,
)
from hydrocli.stages.orthogonal.report import REPORT
from hydrocli.stages.orthogonal.results import RESULT_KEYS
from hydrocli.stages.orthogonal.steps import level_values
from hydrocli.stages.orthogonal.summary import format_table, summary_markdown
from hydrocli.stages.physics import record_controller

__all__ = [
    "STAGE",
    "DEFAULT_FACTORS",
    "DEFAULT_SCALE",
    "GAIN_GROUP",
    "REQUIRES",
    "UNITS",
    "Factor",
    "Params",
    "analyse_table",
    "figures",
    "format_table",
    "level_values",
    "run",
    "select_factors",
    "summary_markdown",
]


def run(params: Params, ctx: StageContext) -> StageOutput:
    """Check the nominal model, simulate every row, analyse, cross-check and conclude (or analyse
    the measured table ``ctx.from_table``).
    """
    if ctx.from_table is not None:
        return analyse_table(ctx.from_table, params)
    nominal, plant = steps.nominal_model(ctx)
    ds, nominal_ok, nominal_info = steps.nominal_check(nominal, plant, params, ctx)
    dsg = steps.make_design(params, ctx)
    spread, spread_info = steps.stable_spread(params, dsg, nominal, ctx)
    values = level_values(params, nominal, spread)
    X_rows, models = steps.models_for(dsg.rows, dsg.names, values, nominal)
    sens_models = simulation.sensitivity_models(nominal, dsg.names, params.sensitivity_step)
    sim = steps.simulate(models + sens_models, params, ctx)
    rows_sim = steps.take(sim, slice(0, len(models)))
    idx = dsg.index(dsg.levels)
    runs = steps.take(rows_sim, idx)
    X = X_rows[idx]
    ds.update(design_datasets(dsg.names, dsg.levels, X, dsg.array.table))
    ds.update(steps.run_datasets(runs, params.amplitude))
    ana, res = analyse(dsg.levels, runs.values, dsg.names, params, len(idx) - 1, X)
    ds.update(ana)
    checks = [
        nominal_ok,
        _stable_check(runs, spread_info),
        effect_check(res, runs.values[res["rank_by"]], params.min_effect, params.min_spread),
    ]
    rob, rob_check = steps.robustness(dsg, rows_sim.values[res["rank_by"]], params, res["selected"])
    sens, sens_ranking, sens_check = steps.sensitivity(
        steps.take(sim, slice(len(models), None)), dsg.names, values, params, res
    )
    checks += [c for c in (rob_check, sens_check) if c is not None]
    res["checks"] = checks
    res.update(_simulated_results(params, dsg, values, nominal, runs, spread_info))
    res.update({"nominal_check": nominal_info, "robustness": rob, "sensitivity": sens})
    if spread < 1.0:
        warnings.warn(spread_info["reason"], HydroWarning, stacklevel=2)
    for group in sens.get("acting_as_one") or []:
        warnings.warn(
            f"{' and '.join(group)} act as one on the {params.rank_by} step response (their "
            "local sensitivities, as time series, are parallel within "
            f"{100 * (1 - CORRELATION_LIMIT):g} %): the ranking cannot say which of them to "
            "identify -- the identify stage's identifiability analysis on its own record does",
            HydroWarning,
            stacklevel=2,
        )
    conclude(res, params, sens_ranking)
    return record_controller(StageOutput(ds, res), ctx)


def _stable_check(runs: simulation.Runs, spread_info: dict[str, Any]) -> dict[str, Any]:
    """``runs_stable``: runs unstable at the requested levels, or in the simulation (0 expected).

    The automatic shrink makes every simulated run stable, so the simulation alone could never
    fail this check; the design *as requested* can: a shrunk design answers a narrower
    question than the one asked.
    """

    asked = list(spread_info.get("unstable_as_requested") or [])
    simulated = [i + 1 for i, f in enumerate(runs.flags) if f & simulation.UNSTABLE]
    bad = sorted({*asked, *simulated})
    used = spread_info.get("used", 1.0)
    return check(
        "runs_stable",
        float(len(bad)),
        0.0,
        "runs",
        "<=",
        f"{len(bad)} of {len(runs.flags)} runs unstable"
        + (f" (runs {', '.join(map(str, bad))})" if bad else "")
        + (
            f" at the requested levels: the 'scale' spreads were shrunk to {used:g} of the "
            "requested (in log) to run the test"
            if asked
            else ""
        ),
    )


def _simulated_results(
    params: Params,
    dsg: steps.Design,
    values: dict[str, list],
    nominal: Any,
    runs: simulation.Runs,
    spread_info: dict[str, Any],
) -> dict[str, Any]:

    base = nominal.as_dict()
    return {
        "array": dsg.array.name,
        "runs": int(dsg.levels.shape[0]),
        "mode": "simulated",
        "factors": {
            f: {
                "column": c + 1,
                "levels": values[f],
                "unit": UNITS[f],
                "given_as": "levels" if params.factors[f].levels is not None else "scale",
                "nominal": base[f],
            }
            for f, c in zip(dsg.names, dsg.columns, strict=True)
        },
        "unassigned_columns": len(dsg.array.levels) - len(dsg.columns),
        "spread": spread_info,
        "flags": {
            k: [i + 1 for i, fl in enumerate(runs.flags) if fl & bit]
            for k, bit in simulation.FLAGS.items()
        },
    }


STAGE = Stage(
    name="orthogonal",
    params=Params,
    requires=REQUIRES,
    run=run,
    figures=figures,
    summary=summary_markdown,
    result_keys=RESULT_KEYS,
    report=REPORT,
)
