"""The ``tune`` stage's computation and its :class:`~hydrocli.stages.base.Stage`; what it does
and what it writes: :mod:`hydrocli.stages.tune`."""

from __future__ import annotations

from typing import Any

from hydrocli.control.bppid import BPPID
from hydrocli.control.pid import PID, discretise_plant
from hydrocli.control.store import load_controllers as load
from hydrocli.control.store import to_datasets
from hydrocli.outputs import checks_failed
from hydrocli.stages.base import Stage, StageContext, StageOutput
from hydrocli.stages.physics import record_controller
from hydrocli.stages.tune import steps as S
from hydrocli.stages.tune.checks import loop_checks
from hydrocli.stages.tune.credit import bppid_credit
from hydrocli.stages.tune.figures import figures
from hydrocli.stages.tune.learning import learning_checks
from hydrocli.stages.tune.params import (
    REQUIRES,
    BPPIDSettings,
    OptimiserSettings,
    Params,
    PIDGains,
    Scenario,
    default_scenarios,
)
from hydrocli.stages.tune.report import REPORT
from hydrocli.stages.tune.results import RESULT_KEYS
from hydrocli.stages.tune.robustness import robustness
from hydrocli.stages.tune.steps import plant_model
from hydrocli.stages.tune.summary import summary_markdown

__all__ = [
    "STAGE",
    "Params",
    "REQUIRES",
    "run",
    "figures",
    "load_controllers",
    "summary_markdown",
    "PIDGains",
    "BPPIDSettings",
    "OptimiserSettings",
    "Scenario",
    "default_scenarios",
    "plant_model",
]


def run(params: Params, ctx: StageContext) -> StageOutput:
    """Tune and compare the PID, the optimised PID and the BP-PID on every scenario.

    Parameters
    ----------
    params : Params
        The stage's manifest keys.
    ctx : hydrocli.stages.base.StageContext
        ``ctx.inputs["identify"]`` gives the plant model (or the bench's physics with
        ``model: nominal``); ``ctx.controller`` the PID gains and sample time [s];
        ``ctx.executor`` runs the robustness draws.

    Returns
    -------
    hydrocli.stages.base.StageOutput
        Per scenario and controller the time series (``<scenario>/<controller>/...``:
        reference and output [V], control effort [V], gains), the exported controllers, and
        ``results`` with step metrics (settling time [s], overshoot [%], ...), the effect of
        the BP-PID's online learning and, if asked, the robustness distributions.

    Raises
    ------
    hydrocli.errors.InputError
        If the plant model cannot be had (see :func:`plant_model`).
    """

    ts = params.sample_time or ctx.controller.sample_time
    tf, source = plant_model(params, ctx)
    plant = discretise_plant(tf, ts)
    n = int(round(params.duration / ts)) + 1
    ctrls, info = S.build_controllers(params, ctx, ts, plant)
    inputs = [S.scenario_inputs(sc, ctx, tf, n, ts) for sc in params.scenarios]
    sims, exported, learning = S.simulate(params, ctx, ctrls, plant, inputs, ts)
    datasets, metrics = S.scenario_datasets(params, ctrls, sims, n, ts)
    for key, c in exported.items():
        datasets.update(to_datasets(key, c))
    limits = info.get("optimiser", {}).get("constraints") or S.constraints(
        params, ctx, ts, plant, S.fixed_pid(params, ctx, ts)
    )
    loop, checks = loop_checks(params, ctx, ctrls, exported, sims, metrics, inputs, tf, ts, limits)
    results = S.results_of(params, ctrls, exported, metrics, info, tf, source, ts)
    results["loop"] = loop
    if learning:
        results["bppid_learning"] = learning
        results["checks"] = learning_checks(learning, params.bppid.max_learning_loss)
        results["checks_failed"] = checks_failed(results["checks"])
    if "bppid" in ctrls:
        credit_ds, results["bppid_credit"] = bppid_credit(
            params, ctx, ctrls, plant, inputs, ts, metrics
        )
        datasets.update(credit_ds)
        results["headline"] = results["bppid_credit"]["headline"]
    if params.robustness is not None:
        rob_datasets, results["robustness"] = robustness(params, ctx, ctrls, source, ts, n)
        datasets.update(rob_datasets)
        checks = [*checks, *results["robustness"]["checks"]]
    results["checks"] = [*results.get("checks", []), *checks]
    results["checks_failed"] = checks_failed(results["checks"])
    return record_controller(StageOutput(datasets, results), ctx)


def load_controllers(artefact: Any) -> dict[str, PID | BPPID]:
    """The tuned controllers of a tune artefact (:func:`hydrocli.control.store.load_controllers`).

    Parameters
    ----------
    artefact : hydrocli.artefacts.Artefact
        A tune artefact.

    Returns
    -------
    dict
        ``{name: PID | BPPID}`` in the stored order.
    """

    return load(artefact)


STAGE = Stage(
    name="tune",
    params=Params,
    requires=REQUIRES,
    run=run,
    figures=figures,
    summary=summary_markdown,
    result_keys=RESULT_KEYS,
    report=REPORT,
)
