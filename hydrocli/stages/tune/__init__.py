"""Stage ``tune``: compare PID, BP-PID and an optimised PID on the identified model.

The plant is the identified
continuous transfer function (identify artefact, datasets ``model/num`` and ``model/den``,
highest power first, V -> V), sampled with a zero-order hold at the controller sample time; or,
with ``model: nominal``, the linearised physics of the manifest's bench.

Controllers
    ``pid``        the manifest's fixed gains (per sample, Eq. 19);
    ``optimised``  fixed gains minimising ITAE with overshoot and peak-|u| limits (scipy);
    ``bppid``      the 4-12-3 BP network tuning Eq. 19 online, from seeded initial weights.
Each runs every scenario (unit step, force levels, a plant-gain change part-way, sensor noise)
from rest; BP-PID starts every scenario from the same initial weights and learns online.

Artefact: per scenario ``<scenario>/t`` and ``<scenario>/<controller>/{r,y,u,e,gains}``; the
tuned controllers under ``controllers/`` (:mod:`hydrocli.control.store`; rebuild them with
:func:`load_controllers`); ``results`` has the metrics table, margins, the robustness summary
and the effect of the BP-PID's online learning.
"""

from __future__ import annotations

import math
from typing import Any

import control
import numpy as np

from hydrocli.control import kernels
from hydrocli.control import robustness as rb
from hydrocli.control.bppid import BPPID, init_weights, model_jacobian
from hydrocli.control.design import (
    closed_loop_poles,
    loop_margins,
    optimise_pid,
    step_cost,
    worst_damping,
)
from hydrocli.control.metrics import step_metrics
from hydrocli.control.pid import PID, discretise_plant
from hydrocli.control.store import load_controllers, to_datasets
from hydrocli.errors import InputError
from hydrocli.stages.base import Dataset, StageContext, StageOutput
from hydrocli.stages.tune.figures import figures
from hydrocli.stages.tune.params import (
    BPPIDSettings,
    OptimiserSettings,
    Params,
    PIDGains,
    Scenario,
    default_scenarios,
)
from hydrocli.stages.tune.summary import summary_markdown

__all__ = [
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


REQUIRES = ("identify",)


# --------------------------------------------------------------------------- run
def plant_model(params: Params, ctx: StageContext) -> tuple[control.TransferFunction, str]:
    """The continuous plant (V -> V) and where it came from.

    Parameters
    ----------
    params : Params
        The stage's manifest keys (``model``: identified or nominal).
    ctx : hydrocli.stages.base.StageContext
        ``ctx.inputs["identify"]`` holds the identified model; ``ctx.bench`` the physics.

    Returns
    -------
    plant : control.TransferFunction
        Controller output [V] -> sensor voltage [V], continuous time.
    source : str
        ``"identified"`` or ``"nominal"``.

    Raises
    ------
    hydrocli.errors.InputError
        If ``model`` is ``identified`` but there is no identify artefact, or its model is not a
        finite transfer function.
    """
    art = ctx.inputs.get("identify")
    if art is not None and params.model == "identified":
        num = np.asarray(art["model/num"], dtype=float).ravel()
        den = np.asarray(art["model/den"], dtype=float).ravel()
        if den.size < 2 or not np.all(np.isfinite(np.concatenate([num, den]))):
            raise InputError(
                "tune: the identify artefact's model/num, model/den are not a "
                "finite transfer function"
            )
        return control.tf(num, den), "identified"
    if params.model == "identified":
        raise InputError(
            "tune: model 'identified' needs the identify artefact (add "
            "'reads: [identify]'), or set stages.tune.model: nominal"
        )
    from hydrocli.plant.linear import from_physical
    from hydrocli.stages.physics import plant_params

    return from_physical(plant_params(ctx.bench, ctx.inputs)).tf(), "nominal"


def _reference(sc: Scenario, n: int, ts: float, K_fF: float) -> np.ndarray:
    amp = sc.force * K_fF if sc.force is not None else sc.amplitude
    r = np.full(n, float(amp))
    if sc.change_at is not None and sc.after is not None:
        r[int(round(sc.change_at / ts)) :] = sc.after
    return r


def _fixed_pid(params: Params, ctx: StageContext, ts: float) -> PID:
    g = params.pid or ctx.controller
    c = ctx.controller
    return PID(g.kp, g.ki, g.kd, ts, c.output_limit, c.derivative_filter)


def _bppid(params: Params, ctx: StageContext, ts: float, plant: Any) -> BPPID:
    b, c = params.bppid, ctx.controller
    sens: str | float = "sign" if b.sensitivity == "sign" else model_jacobian(plant, ts)
    w = init_weights(b.hidden, ctx.rng("bppid", "weights"), b.init_scale)
    return BPPID(
        ts,
        b.hidden,
        b.kp_range,
        b.ki_range,
        b.kd_range,
        b.learning_rate,
        b.momentum,
        sens,
        c.output_limit,
        c.derivative_filter,
        ctx.bench.sensor.range * ctx.bench.sensor.gain,
        weights=w,
        learning=b.learning,
    )


def _optimised(params: Params, ctx: StageContext, ts: float, plant: Any, x0: tuple) -> tuple:
    o, c = params.optimiser, ctx.controller
    seed = int(ctx.rng("optimiser").integers(2**31 - 1))
    res = optimise_pid(
        plant,
        ts,
        bounds=(o.kp_bounds, o.ki_bounds, o.kd_bounds),
        duration=params.duration,
        overshoot_max=o.overshoot_max,
        effort_max=o.effort_max,
        damping_min=o.damping_min,
        output_limit=c.output_limit,
        derivative_filter=c.derivative_filter,
        seed=seed,
        maxiter=o.maxiter,
        popsize=o.popsize,
        x0=x0,
    )
    return res.pid_, {"cost": res.cost_, "evaluations": res.n_evaluations_, "seed": seed}


def _segments(sc: Scenario, sim: dict, ts: float) -> dict[str, dict]:
    t, y, r, u = sim["t"], sim["y"], sim["r"], sim["u"]
    if sc.change_at is None:
        return {"step": step_metrics(t, y, r=r, u=u).as_dict()}
    k = int(round(sc.change_at / ts))
    out = {"step": step_metrics(t[:k], y[:k], r=r[:k], u=u[:k]).as_dict()}
    out["after_change"] = step_metrics(t[k:], y[k:], r=r[k:], u=u[k:], t_step=t[k]).as_dict()
    return out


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
    pid = _fixed_pid(params, ctx, ts)
    ctrls: dict[str, Any] = {}
    info: dict[str, Any] = {}
    for name in params.controllers:
        if name == "pid":
            ctrls[name] = pid
        elif name == "optimised":
            ctrls[name], info["optimiser"] = _optimised(params, ctx, ts, plant, pid.gains)
        else:
            ctrls[name] = _bppid(params, ctx, ts, plant)
    datasets: dict[str, Dataset] = {}
    metrics: dict[str, dict[str, Any]] = {}
    exported = dict(ctrls)
    learning: dict[str, dict[str, float]] = {}
    inputs = [_scenario_inputs(sc, ctx, tf, n, ts) for sc in params.scenarios]
    sims: dict[str, list[dict]] = {}
    with ctx.progress("tune scenarios", len(params.scenarios) * len(ctrls)) as task:
        for key, ctrl in ctrls.items():
            c = ctrl.copy() if isinstance(ctrl, BPPID) else ctrl
            sims[key], state = _run_scenarios(plant, c, inputs, ts)
            if isinstance(c, BPPID):
                frozen = ctrl.copy()
                frozen.learning = False
                ref, _ = _run_scenarios(plant, frozen, inputs, ts)
                for sc, a, b in zip(params.scenarios, sims[key], ref, strict=True):
                    learning[sc.name] = _learning_effect(a, b)
                if params.bppid.export == "trained":  # as it ended the first scenario
                    kernels.unpack(c, *(a[0] for a in state))
                    exported[key] = c
            task.advance(len(params.scenarios))
    for i, sc in enumerate(params.scenarios):  # datasets in scenario, controller order
        datasets[f"{sc.name}/t"] = Dataset(np.arange(n) * ts, "s", "time")
        metrics[sc.name] = {}
        for key in ctrls:
            datasets.update(_series(sc.name, key, sims[key][i]))
            metrics[sc.name][key] = _segments(sc, sims[key][i], ts)
    for key, c in exported.items():
        datasets.update(to_datasets(key, c))
    results = _results(params, ctrls, exported, metrics, info, tf, source, ts)
    if learning:
        results["bppid_learning"] = learning
    if params.robustness is not None:
        rob_datasets, results["robustness"] = _robustness(params, ctx, ctrls, source, ts, n)
        datasets.update(rob_datasets)
    return StageOutput(datasets, results)


def _robustness(
    params: Params, ctx: StageContext, ctrls: dict[str, Any], source: str, ts: float, n: int
) -> tuple[dict[str, Dataset], dict[str, Any]]:
    """Every controller, from its initial state, on plants drawn around the tuned model.

    The spreads scale parameters of the structured model (Eq. 12): the identify artefact's
    ``results["model"]``, or the bench's linearised physics with ``model: nominal``.  Only the
    scenario's reference is used (not its noise or plant change).
    """
    s = params.robustness
    assert s is not None
    sc = next(x for x in params.scenarios if x.name == (s.scenario or params.scenarios[0].name))
    r = _reference(sc, n, ts, ctx.bench.sensor.gain)
    art = ctx.inputs.get("identify")
    if source == "identified" and art is not None and "model" in art.results:
        centre = dict(art.results["model"])
    else:
        from hydrocli.plant.linear import from_physical
        from hydrocli.stages.physics import plant_params

        centre = from_physical(plant_params(ctx.bench, ctx.inputs)).as_dict()
    with ctx.progress("robustness draws", s.draws) as task:
        factors, values = rb.monte_carlo(
            centre,
            ctrls,
            r,
            ts,
            s,
            ctx.rng("robustness"),
            ctx.executor,
            task,
        )
    names = list(ctrls)
    ds = {
        "robustness/factors": Dataset(
            factors, "", f"parameter multipliers per draw: {', '.join(s.spreads)}"
        )
    }
    for j, name in enumerate(names):
        for k, (metric, unit) in enumerate(rb.METRICS.items()):
            ds[f"robustness/{name}/{metric}"] = Dataset(
                values[:, j, k], unit, f"{metric} per draw ({sc.name}; NaN: undefined)"
            )
    summary = rb.summarise(names, values)
    return ds, {
        "draws": s.draws,
        "distribution": s.distribution,
        "spreads": dict(s.spreads),
        "scenario": sc.name,
        "centre": source,
        "summary": summary,
        "verdict": rb.verdict(summary),
    }


def _scenario_inputs(sc: Scenario, ctx: StageContext, tf: Any, n: int, ts: float) -> tuple:
    """Reference, sensor noise (or None) and plant change (or None) of one scenario."""
    K_fF = ctx.bench.sensor.gain
    r = _reference(sc, n, ts, K_fF)
    noise = ctx.rng("noise", sc.name).normal(0.0, sc.noise * K_fF, n) if sc.noise else None
    if sc.change_at is None:
        return r, noise, None
    return r, noise, (int(round(sc.change_at / ts)), discretise_plant(sc.change_gain * tf, ts))


def _run_scenarios(plant: tuple, c: Any, inputs: list[tuple], ts: float) -> tuple[list, tuple]:
    """Every scenario from rest in one compiled batch; per-scenario results and end states."""
    c.reset()
    n = inputs[0][0].size
    r = np.array([x[0] for x in inputs])
    noise = np.array([np.zeros(n) if x[1] is None else x[1] for x in inputs])
    out = kernels.simulate_batch([plant] * len(inputs), c, r, noise, changes=[x[2] for x in inputs])
    t = np.arange(n) * ts
    sims = [
        {"t": t, "r": r[i], **{k: out[k][i] for k in ("y", "u", "e", "gains")}}
        for i in range(len(inputs))
    ]
    return sims, out["state"]


def _learning_effect(sim: dict, frozen: dict) -> dict[str, float]:
    """IAE with online learning vs the same initial network frozen: does learning help?"""
    iae = lambda out: float(np.trapezoid(np.abs(out["r"] - out["y"]), out["t"]))  # noqa: E731
    return {
        "iae_learning": iae(sim),
        "iae_frozen": iae(frozen),
        "improvement_percent": 100.0 * (1.0 - iae(sim) / iae(frozen)) if iae(frozen) else math.nan,
    }


def _series(sc: str, name: str, sim: dict) -> dict[str, Dataset]:
    base = f"{sc}/{name}"
    return {
        f"{base}/r": Dataset(sim["r"], "V", "reference (sensor volts)"),
        f"{base}/y": Dataset(sim["y"], "V", "plant output (sensor volts, without noise)"),
        f"{base}/u": Dataset(sim["u"], "V", "controller output (amplifier input)"),
        f"{base}/e": Dataset(sim["e"], "V", "error seen by the controller"),
        f"{base}/gains": Dataset(sim["gains"], "", "per-sample (kp, ki, kd) in use"),
    }


def _results(params, ctrls, exported, metrics, info, tf, source, ts) -> dict[str, Any]:
    num, den = (np.asarray(a, dtype=float).ravel().tolist() for a in (tf.num[0][0], tf.den[0][0]))
    out_c: dict[str, Any] = {}
    for name, c in ctrls.items():
        entry: dict[str, Any] = {
            "type": "bppid" if isinstance(c, BPPID) else "pid",
            "initial_gains": list(c.gains),
        }
        if isinstance(c, PID):
            entry["continuous_gains"] = list(c.continuous_gains())
            entry["margins"] = loop_margins(tf, c)
            entry["step_cost"] = step_cost(
                tf,
                c,
                duration=params.duration,
                overshoot_max=params.optimiser.overshoot_max,
                effort_max=params.optimiser.effort_max,
                damping_min=params.optimiser.damping_min,
            )
            entry["worst_damping"] = worst_damping(closed_loop_poles(tf, c), ts)
        else:
            first = params.scenarios[0].name
            entry["final_gains"] = list(exported[name].gains)
            entry["exported"] = params.bppid.export + (
                f" (after {first})" if params.bppid.export == "trained" else ""
            )
        out_c[name] = entry
    if "optimiser" in info:
        out_c["optimised"]["optimiser"] = info["optimiser"]
    return {
        "model": {"source": source, "num": num, "den": den},
        "sample_time": ts,
        "duration": params.duration,
        "controller_order": list(ctrls),
        "scenario_order": [sc.name for sc in params.scenarios],
        "controllers": out_c,
        "metrics": metrics,
        "table": _table(metrics),
    }


def _table(metrics: dict) -> list[dict[str, Any]]:
    rows = []
    for sc, per in metrics.items():  # insertion order: scenarios, then controllers
        for name, segs in per.items():
            for seg, m in segs.items():
                rows.append(
                    {
                        "scenario": sc,
                        "controller": name,
                        "segment": seg,
                        **{
                            k: m[k]
                            for k in (
                                "settling_time_2",
                                "settling_time_5",
                                "overshoot",
                                "rise_time",
                                "iae",
                                "itae",
                                "control_effort",
                                "settled",
                            )
                        },
                    }
                )
    return rows
