"""Named steps of the ``tune`` stage: plant, controllers, scenarios, results."""

from __future__ import annotations

import math
from typing import Any

import control
import numpy as np

from hydrocli.control import kernels
from hydrocli.control.bppid import BPPID, init_weights, model_jacobian
from hydrocli.control.closed_loop import step_response
from hydrocli.control.design import (
    closed_loop_poles,
    hf_gain,
    loop_margins,
    noise_gain,
    optimise_pid,
    step_cost,
    worst_damping,
)
from hydrocli.control.metrics import step_metrics
from hydrocli.control.pid import PID, discretise_plant
from hydrocli.errors import InputError
from hydrocli.plant.linear import from_physical
from hydrocli.stages.base import Dataset, StageContext
from hydrocli.stages.physics import plant_params, reference_force
from hydrocli.stages.tune.params import Params, Scenario

__all__ = [
    "plant_model",
    "fixed_pid",
    "step_volts",
    "design_amplitude",
    "constraints",
    "make_bppid",
    "build_controllers",
    "scenario_inputs",
    "run_scenarios",
    "simulate",
    "scenario_datasets",
    "segments",
    "results_of",
    "num_den",
]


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

    # with the bench's spool lag: the linearisation of the plant the bench simulator runs
    return from_physical(plant_params(ctx.bench, ctx.inputs), valve_lag=True).tf(), "nominal"


def step_volts(sc: Scenario, ctx: StageContext) -> float:
    """A scenario's step [sensor V]: its fraction of the reference force, its force, or its
    amplitude."""
    K_fF = ctx.bench.sensor.gain
    if sc.fraction is not None:
        return float(sc.fraction * reference_force(ctx.bench, ctx.inputs) * K_fF)
    return float(sc.force * K_fF if sc.force is not None else sc.amplitude)


def _noise_volts(sc: Scenario, ctx: StageContext) -> float:
    if sc.noise_fraction is not None:
        return sc.noise_fraction * reference_force(ctx.bench, ctx.inputs) * ctx.bench.sensor.gain
    return float(sc.noise) * ctx.bench.sensor.gain


def _reference(sc: Scenario, n: int, ts: float, ctx: StageContext) -> np.ndarray:

    r = np.full(n, step_volts(sc, ctx))
    if sc.change_at is not None and sc.after is not None:
        r[int(round(sc.change_at / ts)) :] = sc.after
    return r


def fixed_pid(params: Params, ctx: StageContext, ts: float) -> PID:
    """The manifest's PID (``stages.tune.pid`` or ``controller:``) at sample time ``ts`` [s]."""
    g = params.pid or ctx.controller
    c = ctx.controller
    return PID(g.kp, g.ki, g.kd, ts, c.output_limit, c.derivative_filter, params.computation_delay)


def design_amplitude(params: Params, ctx: StageContext) -> float:
    """The optimiser's design step [V]: the first scenario's step."""
    return step_volts(params.scenarios[0], ctx)


def constraints(
    params: Params, ctx: StageContext, ts: float, plant: tuple, pid: PID
) -> dict[str, Any]:
    """The optimised PID's constraints, resolved against the manifest PID on this model.

    ``effort_max`` [V] and ``noise_gain_max`` [V/V] default to ratios of what the manifest PID
    does on the design step; ``basis`` says in words how each was set.
    """
    o = params.optimiser
    amp = design_amplitude(params, ctx)
    peak = float(np.max(np.abs(step_response(plant, pid, amp, params.duration)["u"])))
    ng = noise_gain(plant, pid)
    effort = o.effort_max if o.effort_max is not None else o.effort_ratio * peak
    noise = o.noise_gain_max if o.noise_gain_max is not None else o.noise_ratio * ng
    fr = None if o.filter_samples is None else [f * ts for f in o.filter_samples]
    return {
        "amplitude": amp,
        "overshoot_max": o.overshoot_max,
        "effort_max": float(effort),
        "noise_gain_max": float(noise),
        "damping_min": o.damping_min,
        "derivative_filter_range": fr,
        "basis": {
            "effort_max": "given"
            if o.effort_max is not None
            else f"{o.effort_ratio:g} x the manifest PID's peak |u| ({peak:.3g} V) on the "
            f"{amp:g} V design step",
            "noise_gain_max": "given"
            if o.noise_gain_max is not None
            else f"{o.noise_ratio:g} x the manifest PID's noise gain ({ng:.3g} V/V: RMS of u "
            "per RMS of white sensor noise)",
        },
    }


def make_bppid(
    params: Params, ctx: StageContext, ts: float, plant: tuple, rng: np.random.Generator
) -> BPPID:
    """The manifest's BP-PID with initial weights drawn from ``rng``."""
    b, c = params.bppid, ctx.controller
    sens: str | float = "sign" if b.sensitivity == "sign" else model_jacobian(plant, ts)
    w = init_weights(b.hidden, rng, b.init_scale)
    g = params.pid or c
    scale = ctx.bench.sensor.range * ctx.bench.sensor.gain
    try:
        kp_r, ki_r, kd_r = b.ranges((g.kp, g.ki, g.kd))
        eta = b.rate(1.0 if sens == "sign" else float(sens), kp_r[1] - kp_r[0], scale)
    except ValueError as exc:
        raise InputError(f"tune: {exc}") from None
    return BPPID(
        ts,
        b.hidden,
        kp_r,
        ki_r,
        kd_r,
        eta,
        b.momentum,
        sens,
        c.output_limit,
        c.derivative_filter,
        scale,
        weights=w,
        learning=b.learning,
        delay=params.computation_delay,
    )


def _optimised(params: Params, ctx: StageContext, ts: float, plant: Any, pid: PID) -> tuple:

    o, c = params.optimiser, ctx.controller
    seed = int(ctx.rng("optimiser").integers(2**31 - 1))
    lim = constraints(params, ctx, ts, plant, pid)
    fr = lim["derivative_filter_range"]
    res = optimise_pid(
        plant,
        ts,
        bounds=(o.kp_bounds, o.ki_bounds, o.kd_bounds),
        duration=params.duration,
        amplitude=lim["amplitude"],
        overshoot_max=o.overshoot_max,
        effort_max=lim["effort_max"],
        damping_min=o.damping_min,
        output_limit=c.output_limit,
        derivative_filter=c.derivative_filter,
        seed=seed,
        maxiter=o.maxiter,
        popsize=o.popsize,
        x0=pid.gains,
        noise_gain_max=lim["noise_gain_max"],
        filter_bounds=None if fr is None else (fr[0], fr[1]),
        delay=params.computation_delay,
    )
    info = {"cost": res.cost_, "evaluations": res.n_evaluations_, "seed": seed}
    return res.pid_, {**info, "constraints": lim}


def build_controllers(
    params: Params, ctx: StageContext, ts: float, plant: tuple
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The controllers the manifest lists, in its order, and what their design found
    (``info["optimiser"]``: the optimised PID's cost, evaluations, seed and constraints)."""
    pid = fixed_pid(params, ctx, ts)
    ctrls: dict[str, Any] = {}
    info: dict[str, Any] = {}
    for name in params.controllers:
        if name == "pid":
            ctrls[name] = pid
        elif name == "optimised":
            ctrls[name], info["optimiser"] = _optimised(params, ctx, ts, plant, pid)
        else:
            ctrls[name] = make_bppid(params, ctx, ts, plant, ctx.rng("bppid", "weights"))
    return ctrls, info


def simulate(
    params: Params,
    ctx: StageContext,
    ctrls: dict[str, Any],
    plant: tuple,
    inputs: list[tuple],
    ts: float,
) -> tuple[dict[str, list[dict]], dict[str, Any], dict[str, dict[str, float]]]:
    """Every controller on every scenario (series per scenario), the controllers handed to the
    bench, and the BP-PID's learning effect per scenario.

    A BP-PID is exported as it ended the first scenario with ``bppid.export: trained``; the
    learning effect compares it with the same initial network frozen.
    """
    sims: dict[str, list[dict]] = {}
    exported = dict(ctrls)
    learning: dict[str, dict[str, float]] = {}
    with ctx.progress("tune scenarios", len(params.scenarios) * len(ctrls)) as task:
        for key, ctrl in ctrls.items():
            c = ctrl.copy() if isinstance(ctrl, BPPID) else ctrl
            sims[key], state = run_scenarios(plant, c, inputs, ts)
            if isinstance(c, BPPID):
                frozen = ctrl.copy()
                frozen.learning = False
                ref, _ = run_scenarios(plant, frozen, inputs, ts)
                for sc, a, b in zip(params.scenarios, sims[key], ref, strict=True):
                    learning[sc.name] = _learning_effect(a, b)
                if params.bppid.export == "trained":  # as it ended the first scenario
                    kernels.unpack(c, *(a[0] for a in state))
                    exported[key] = c
            task.advance(len(params.scenarios))
    return sims, exported, learning


def scenario_datasets(
    params: Params, ctrls: dict[str, Any], sims: dict[str, list[dict]], n: int, ts: float
) -> tuple[dict[str, Dataset], dict[str, dict[str, Any]]]:
    """The series as datasets and the step metrics per scenario, controller and segment."""
    datasets: dict[str, Dataset] = {}
    metrics: dict[str, dict[str, Any]] = {}
    for i, sc in enumerate(params.scenarios):
        datasets[f"{sc.name}/t"] = Dataset(np.arange(n) * ts, "s", "time")
        metrics[sc.name] = {}
        for key in ctrls:
            datasets.update(_series(sc.name, key, sims[key][i]))
            metrics[sc.name][key] = segments(sc, sims[key][i], ts)
    return datasets, metrics


def segments(sc: Scenario, sim: dict, ts: float) -> dict[str, dict]:
    """Step metrics of one run: ``step``, and ``after_change`` when the plant changes part-way."""
    t, y, r, u = sim["t"], sim["y"], sim["r"], sim["u"]
    if sc.change_at is None:
        return {"step": step_metrics(t, y, r=r, u=u).as_dict()}
    k = int(round(sc.change_at / ts))
    out = {"step": step_metrics(t[:k], y[:k], r=r[:k], u=u[:k]).as_dict()}
    out["after_change"] = step_metrics(t[k:], y[k:], r=r[k:], u=u[k:], t_step=t[k]).as_dict()
    return out


def scenario_inputs(sc: Scenario, ctx: StageContext, tf: Any, n: int, ts: float) -> tuple:
    """One scenario's reference [V], sensor noise [V] (or None) and plant change
    ``(sample, plant)`` (or None)."""
    r = _reference(sc, n, ts, ctx)
    sd = _noise_volts(sc, ctx)
    noise = ctx.rng("noise", sc.name).normal(0.0, sd, n) if sd > 0 else None
    if sc.change_at is None:
        return r, noise, None
    return r, noise, (int(round(sc.change_at / ts)), discretise_plant(sc.change_gain * tf, ts))


def run_scenarios(plant: tuple, c: Any, inputs: list[tuple], ts: float) -> tuple[list, tuple]:
    """Every scenario from rest in one compiled batch: the series per scenario and the packed
    end states."""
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


def results_of(
    params: Params,
    ctrls: dict[str, Any],
    exported: dict[str, Any],
    metrics: dict[str, Any],
    info: dict[str, Any],
    tf: Any,
    source: str,
    ts: float,
) -> dict[str, Any]:
    """The stage's results: model, controllers (gains, margins, cost), metrics and table."""
    lim = info.get("optimiser", {}).get("constraints", {})
    out_c: dict[str, Any] = {}
    for name, c in ctrls.items():
        entry: dict[str, Any] = {
            "type": "bppid" if isinstance(c, BPPID) else "pid",
            "initial_gains": list(c.gains),
        }
        if isinstance(c, PID):
            entry["continuous_gains"] = list(c.continuous_gains())
            entry["derivative_filter"] = c.derivative_filter
            entry["margins"] = loop_margins(tf, c)
            entry["step_cost"] = step_cost(
                tf,
                c,
                duration=params.duration,
                amplitude=lim.get("amplitude", 1.0),
                overshoot_max=params.optimiser.overshoot_max,
                effort_max=lim.get("effort_max"),
                damping_min=params.optimiser.damping_min,
                noise_gain_max=lim.get("noise_gain_max"),
            )
            entry["worst_damping"] = worst_damping(closed_loop_poles(tf, c), ts)
            entry["noise_gain"] = noise_gain(tf, c)
            entry["hf_gain"] = hf_gain(c)
        else:
            first = params.scenarios[0].name
            entry["final_gains"] = list(exported[name].gains)
            entry["exported"] = params.bppid.export + (
                f" (after {first})" if params.bppid.export == "trained" else ""
            )
            entry.update(_learning_rate_of(params, c))
        out_c[name] = entry
    if "optimiser" in info:
        out_c["optimised"]["optimiser"] = info["optimiser"]
    return {
        "model": {"source": source, **num_den(tf)},
        "sample_time": ts,
        "computation_delay": params.computation_delay,
        "duration": params.duration,
        "controller_order": list(ctrls),
        "scenario_order": [sc.name for sc in params.scenarios],
        "controllers": out_c,
        "metrics": metrics,
        "table": _table(metrics),
    }


def num_den(tf: Any) -> dict[str, list[float]]:
    """A SISO transfer function's ``num`` and ``den``, highest power first (JSON-able)."""
    num, den = (np.asarray(a, dtype=float).ravel().tolist() for a in (tf.num[0][0], tf.den[0][0]))
    return {"num": num, "den": den}


def _learning_rate_of(params: Params, c: BPPID) -> dict[str, Any]:
    """The BP-PID's eta, the plant sensitivity its update uses, and how eta was set."""
    J = 1.0 if c.sensitivity == "sign" else float(c.sensitivity)
    b = params.bppid
    basis = (
        "given"
        if b.learning_rate is not None
        else f"adaptation {b.adaptation:g} / (|J| {abs(J):.4g} V/V x Kp span {c.span[0]:.4g} "
        f"x S^2 {c.signal_scale:.4g}^2 V^2)"
    )
    return {
        "learning_rate": c.learning_rate,
        "sensitivity": c.sensitivity,
        "learning_rate_basis": basis,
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
                                "settling_time",
                                "settling_band",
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
