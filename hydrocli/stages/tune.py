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
from typing import Any, Literal

import control
import numpy as np
from matplotlib.figure import Figure
from pydantic import Field, field_validator, model_validator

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
from hydrocli.manifest import StageConfig, Strict
from hydrocli.stages.base import Dataset, StageContext, StageOutput
from hydrocli.units import Duration, Force, Quantity, Voltage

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

CONTROLLERS = ("pid", "optimised", "bppid")


def _range(name: str, v: tuple[float, float]) -> tuple[float, float]:
    lo, hi = v
    if not (0.0 <= lo < hi and math.isfinite(hi)):
        raise ValueError(f"{name} must be [lo, hi] with 0 <= lo < hi, got {list(v)}")
    return v


class PIDGains(Strict):
    """Fixed per-sample PID gains (Eq. 19, on the sensor-volt error, output in V)."""

    kp: float = Field(ge=0.0, description="proportional gain (per sample, Eq. 19)")
    ki: float = Field(ge=0.0, description="integral gain per sample (continuous Ki = ki/Ts)")
    kd: float = Field(ge=0.0, description="derivative gain per sample (continuous Kd = kd*Ts)")


class BPPIDSettings(Strict):
    """The BP-neural-network PID: network size, online learning and gain ranges."""

    hidden: int = Field(12, ge=1, description="hidden-layer neurons (Eq. 16)")
    learning_rate: float = Field(5.0, ge=0.0, description="eta of the online update")
    momentum: float = Field(0.05, ge=0.0, lt=1.0, description="alpha of the online update")
    kp_range: tuple[float, float] = Field((0.0, 20.0), description="Kp output range")
    ki_range: tuple[float, float] = Field((0.0, 2.0), description="Ki output range (per sample)")
    kd_range: tuple[float, float] = Field((0.0, 1.0), description="Kd output range (per sample)")
    sensitivity: Literal["model", "sign"] = Field(
        "model",
        description="plant dy/du: the model's first Markov parameter, or the sign of "
        "the measured increments (unreliable on an integrating plant)",
    )
    init_scale: float = Field(0.5, gt=0.0, description="initial weights uniform(-s, s)")
    learning: bool = Field(True, description="online learning on")
    export: Literal["trained", "initial"] = Field(
        "trained", description="weights given to the bench: after the first scenario, or initial"
    )

    @field_validator("kp_range", "ki_range", "kd_range")
    @classmethod
    def _ok(cls, v: tuple[float, float], info: Any) -> tuple[float, float]:
        return _range(info.field_name, v)


class OptimiserSettings(Strict):
    """The PID gain search: constraints and differential-evolution budget."""

    overshoot_max: float = Field(5.0, ge=0.0, description="allowed overshoot [%]")
    effort_max: Voltage | None = Field(None, description="allowed peak |u| (default: limit)")
    damping_min: float = Field(0.3, ge=0.0, lt=1.0, description="least closed-loop pole damping")
    kp_bounds: tuple[float, float] = Field((0.01, 100.0), description="kp search range")
    ki_bounds: tuple[float, float] = Field((1e-5, 10.0), description="ki search range")
    kd_bounds: tuple[float, float] = Field((1e-5, 10.0), description="kd search range")
    maxiter: int = Field(30, ge=1, description="differential-evolution generations")
    popsize: int = Field(10, ge=2, description="population per parameter")

    @field_validator("kp_bounds", "ki_bounds", "kd_bounds")
    @classmethod
    def _ok(cls, v: tuple[float, float], info: Any) -> tuple[float, float]:
        if v[0] <= 0.0:
            raise ValueError(f"{info.field_name} lower bound must be > 0 (searched in log)")
        return _range(info.field_name, v)


class Scenario(Strict):
    """One simulated test: a reference step, with optional noise and plant change."""

    name: str = Field(pattern=r"^[A-Za-z0-9_]+$", description="scenario name")
    amplitude: float = Field(1.0, description="reference step [sensor V] (unit step = 1)")
    force: Force | None = Field(None, description="step as a force (overrides amplitude)")
    noise: Quantity("N", nonneg=True) = Field(  # type: ignore[valid-type]
        0.0, description="force-sensor noise std"
    )
    change_at: Duration | None = Field(None, description="time of a plant change")
    change_gain: float = Field(
        1.0, gt=0.0, description="plant gain factor after the change (a flow-gain K_q change)"
    )
    after: float | None = Field(None, description="reference after change_at [V] (default same)")


def default_scenarios(duration: float) -> tuple[Scenario, ...]:
    """Unit step, three force levels, a halved plant gain half-way, sensor noise.

    Parameters
    ----------
    duration : float
        Simulated time per scenario [s]; the plant change happens at half of it.

    Returns
    -------
    tuple of Scenario
    """
    return (
        Scenario(name="unit_step"),
        Scenario(name="force_2kN", force=2000.0),
        Scenario(name="force_5kN", force=5000.0),
        Scenario(name="force_8kN", force=8000.0),
        Scenario(name="plant_change", change_at=duration / 2, change_gain=0.5, after=2.0),
        Scenario(name="noise", noise=10.0),
    )


class Params(StageConfig):
    """Manifest keys of the ``tune`` stage."""

    model: Literal["identified", "nominal"] = Field(
        "identified", description="plant: the identify artefact's model, or the bench's physics"
    )
    controllers: list[Literal["pid", "optimised", "bppid"]] = Field(
        ["pid", "optimised", "bppid"], min_length=1, description="controllers to compare"
    )
    pid: PIDGains | None = Field(None, description="fixed PID gains (default: controller:)")
    sample_time: Duration | None = Field(None, description="default controller.sample_time")
    duration: Duration = Field(1.0, description="simulated time per scenario")
    bppid: BPPIDSettings = Field(BPPIDSettings(), description="the BP-PID controller")
    optimiser: OptimiserSettings = Field(
        OptimiserSettings(), description="the optimised PID's gain search"
    )
    robustness: rb.RobustnessSettings | None = Field(
        None,
        description="Monte Carlo over plant-parameter spreads: settling-time and "
        "overshoot distributions per controller (runs on the --executor)",
    )
    scenarios: tuple[Scenario, ...] = Field(
        default_scenarios(1.0),
        min_length=1,
        description="default: unit_step, force_2kN/5kN/8kN, plant_change (at duration/2), noise",
    )

    @field_validator("scenarios")
    @classmethod
    def _scenarios(cls, v: tuple[Scenario, ...], info: Any) -> tuple[Scenario, ...]:
        names = [s.name for s in v]
        if len(set(names)) != len(names):
            raise ValueError(f"scenario names must be unique, got {names}")
        duration = info.data.get("duration")
        for s in v:
            if duration is not None and s.change_at is not None and s.change_at >= duration:
                raise ValueError(
                    f"scenario {s.name}: change_at ({s.change_at:g} s) must be "
                    f"< duration ({duration:g} s)"
                )
        return v

    @model_validator(mode="after")
    def _defaults(self) -> Params:
        if "scenarios" not in self.model_fields_set:  # defaults follow the duration
            object.__setattr__(self, "scenarios", default_scenarios(self.duration))
        if len(set(self.controllers)) != len(self.controllers):
            raise ValueError(f"controllers listed twice: {self.controllers}")
        rob, names = self.robustness, [s.name for s in self.scenarios]
        if rob is not None and rob.scenario is not None and rob.scenario not in names:
            raise ValueError(
                f"robustness.scenario {rob.scenario!r} is not a scenario "
                f"(scenarios: {', '.join(names)})"
            )
        return self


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


# --------------------------------------------------------------------------- figures
def figures(art: Any) -> dict[str, Figure]:
    """Step responses compared, BP-PID gains, control effort, robustness, scenarios.

    Parameters
    ----------
    art : hydrocli.artefacts.Artefact
        The tune stage's artefact.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        Figure name -> figure (sensor voltage in V, time in s).
    """
    r = art.results
    names = r["controller_order"]
    scen = r["scenario_order"]
    figs = {"step_responses": _fig_steps(art, scen[0], names)}
    bp = [n for n in names if r["controllers"][n]["type"] == "bppid"]
    if bp:
        figs["bppid_gains"] = _fig_gains(
            art, [s for s in scen if s in ("unit_step", "plant_change")] or scen[:1], bp[0]
        )
    figs["control_effort"] = _fig_effort(art, scen, names)
    if "robustness" in r:
        figs["robustness"] = _fig_robustness(art, names)
    if len(scen) > 1:
        figs["scenarios"] = _fig_scenarios(art, scen, names)
    return figs


def _fig_robustness(art: Any, names: list[str]) -> Figure:
    rob = art.results["robustness"]
    sym = "sd " if rob["distribution"] == "normal" else "+/-"
    fig = Figure(figsize=(10, 4), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, (metric, label) in zip(
        axes,
        (("settling_time", "settling time (2 %) [s]"), ("overshoot", "overshoot [%]")),
        strict=True,
    ):
        data = [art[f"robustness/{n}/{metric}"] for n in names]
        data = [d[np.isfinite(d)] for d in data]
        ax.boxplot(data, tick_labels=names, whis=(5, 95), showfliers=True)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    fig.suptitle(
        f"{rob['draws']} plants drawn around the {rob['centre']} model "
        f"({', '.join(f'{k} {sym}{100 * v:g} %' for k, v in rob['spreads'].items())}); "
        "whiskers 5-95 %",
        fontsize=9,
    )
    return fig


def _fig_steps(art: Any, sc: str, names: list[str]) -> Figure:
    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.add_subplot()
    t = art[f"{sc}/t"]
    ax.plot(t, art[f"{sc}/{names[0]}/r"], "k--", lw=0.8, label="reference")
    for n in names:
        ts = art.results["metrics"][sc][n]["step"]["settling_time_2"]
        lab = f"{n} (t_s,2% = {ts:.3f} s)" if np.isfinite(ts) else f"{n} (not settled)"
        ax.plot(t, art[f"{sc}/{n}/y"], label=lab)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("force-sensor output [V]")
    ax.set_title(
        f"{sc}: step responses",
        fontsize=10,
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def _fig_gains(art: Any, scen: list[str], name: str) -> Figure:
    fig = Figure(figsize=(8, 2.6 * len(scen) + 0.5), layout="constrained")
    axes = fig.subplots(len(scen), 1, squeeze=False)[:, 0]
    for ax, sc in zip(axes, scen, strict=True):
        g = art[f"{sc}/{name}/gains"]
        t = art[f"{sc}/t"]
        for j, lab in enumerate(("Kp", "Ki", "Kd")):
            ax.plot(t, g[:, j], label=f"{lab} (final {g[-1, j]:.3g})")
        ax.set_title(f"BP-PID gains, {sc}", fontsize=10)
        ax.set_ylabel("per-sample gain")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    return fig


def _fig_effort(art: Any, scen: list[str], names: list[str]) -> Figure:
    fig = Figure(figsize=(10, 4), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    t = art[f"{scen[0]}/t"]
    for n in names:
        ax1.plot(t, art[f"{scen[0]}/{n}/u"], label=n)
    ax1.set_xlabel("time [s]")
    ax1.set_ylabel("controller output u [V]")
    ax1.set_title(f"control signal, {scen[0]}", fontsize=10)
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    w = 0.8 / len(names)
    x = np.arange(len(scen))
    for i, n in enumerate(names):
        vals = [art.results["metrics"][s][n]["step"]["control_effort"] for s in scen]
        ax2.bar(x + i * w, vals, w, label=n)
    ax2.set_xticks(x + w * (len(names) - 1) / 2, scen, rotation=30, fontsize=8)
    ax2.set_ylabel("integral |u| dt [V s]")
    ax2.set_title("control effort per scenario (first step)", fontsize=10)
    ax2.legend(fontsize=8)
    return fig


def _fig_scenarios(art: Any, scen: list[str], names: list[str]) -> Figure:
    cols = min(3, len(scen))
    rows = math.ceil(len(scen) / cols)
    fig = Figure(figsize=(4 * cols, 3 * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    for ax, sc in zip(axes, scen, strict=False):
        t = art[f"{sc}/t"]
        ax.plot(t, art[f"{sc}/{names[0]}/r"], "k--", lw=0.8)
        for n in names:
            ax.plot(t, art[f"{sc}/{n}/y"], label=n, lw=1)
        ax.set_title(sc, fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes[len(scen) :]:
        ax.set_visible(False)
    axes[0].legend(fontsize=7)
    fig.supxlabel("time [s]")
    fig.supylabel("output [V]")
    return fig


def summary_markdown(art: Any) -> str:
    """The metrics table, the BP-PID's online-learning effect and robustness, as Markdown.

    Parameters
    ----------
    art : hydrocli.artefacts.Artefact
        The tune stage's artefact.

    Returns
    -------
    str
    """
    r = art.results
    lines = [
        f"# tune: {r['model']['source']} model, Ts = {r['sample_time']:g} s",
        "",
        "| scenario | controller | segment | t_s 2 % [s] | t_s 5 % [s] | overshoot [%] "
        "| IAE | effort [V s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in r["table"]:
        lines.append(
            f"| {row['scenario']} | {row['controller']} | {row['segment']} | "
            f"{_fmt(row['settling_time_2'], 'not settled')} | "
            f"{_fmt(row['settling_time_5'], 'not settled')} | "
            f"{_fmt(row['overshoot'])} | {_fmt(row['iae'])} | "
            f"{_fmt(row['control_effort'])} |"
        )
    if "bppid_learning" in r:
        lines += [
            "",
            "## BP-PID online learning vs the same network frozen (whole-run IAE)",
            "",
            "| scenario | IAE learning | IAE frozen | change [%] |",
            "|---|---|---|---|",
        ]
        for sc, v in r["bppid_learning"].items():
            lines.append(
                f"| {sc} | {_fmt(v['iae_learning'])} | {_fmt(v['iae_frozen'])} | "
                f"{_fmt(v['improvement_percent'])} |"
            )
    if "robustness" in r:
        rob = r["robustness"]
        lines += [
            "",
            f"## Robustness: {rob['draws']} plants ({rob['distribution']}, {rob['scenario']})",
            "",
            "| controller | t_s median [s] | t_s p95 [s] | overshoot median [%] | "
            "overshoot p95 [%] | settled |",
            "|---|---|---|---|---|---|",
        ]
        for name, s in rob["summary"].items():
            st, ov = s["settling_time"], s["overshoot"]
            lines.append(
                f"| {name} | {_fmt(st['median'])} | {_fmt(st['p95'])} | "
                f"{_fmt(ov['median'])} | {_fmt(ov['p95'])} | "
                f"{100 * s['settled_fraction']:.0f} % |"
            )
    return "\n".join(lines) + "\n"


def _fmt(v: Any, nan: str = "n/a") -> str:
    if v is None:
        return "-"
    if isinstance(v, list):
        return " / ".join(_fmt(x) for x in v)
    if isinstance(v, float):
        return nan if math.isnan(v) else f"{v:.4g}"
    return str(v)
