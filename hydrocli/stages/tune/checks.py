"""Tune checks its loops: settling, margins, noise gain and effort of every controller.

Every controller, in every scenario, must settle within ``limits.settling_time_max`` and keep
``limits.gain_margin_min`` / ``limits.phase_margin_min``, on the plant tune designed on and,
in a simulated run, on the bench's linearisation at each scenario's load (the truth the
bench simulator runs): a controller that settles on an identified model whose static gain is
30 times too small, but 4 times slower on the bench, fails here before the bench runs it.  A
BP-PID's gains move, so its margins are those of the fixed PID at the gain sets it holds (its
initial and exported gains and, in every scenario, its final gains and its most aggressive
ones, the largest gain at the Nyquist frequency): the frozen-gain margins, the worst of them.
Every controller is held to the noise-gain and peak-effort limits the optimised PID is
designed to (:func:`hydrocli.stages.tune.steps.constraints`); the PID those limits are
derived from is not checked against itself (that check could not fail).

Settling in a scenario with sensor noise is measured on the band
``max(2 %, limits.noise_band_sigmas x the output's measured noise std / step)``
(:mod:`hydrocli.stages.settling`), so that the number is the transient's, not the noise's.

Checks (:func:`hydrocli.outputs.check`; the ``cause`` says where a failure comes from):

``<controller>_settling`` / ``<controller>_settling_linearised``
    the slowest settling over the scenarios [s] <= the limit (NaN: one does not settle);
``<controller>_gain_margin`` / ``..._linearised``, ``<controller>_phase_margin`` / ``...``
    the least margin [dB] / [deg] >= the limit (an unstable loop fails);
``<controller>_noise_gain``
    RMS of u per RMS of sensor noise [V/V] <= ``noise_gain_max``;
``<controller>_effort``
    peak |u| on the design scenario's step [V] <= ``effort_max``.
"""

from __future__ import annotations

import math
from typing import Any

import control
import numpy as np

from hydrocli.control import kernels
from hydrocli.control.bppid import BPPID
from hydrocli.control.design import loop_margins, noise_gain
from hydrocli.control.metrics import TAIL
from hydrocli.control.pid import PID, discretise_plant
from hydrocli.outputs import check
from hydrocli.plant.linear import from_physical
from hydrocli.stages import settling
from hydrocli.stages.base import StageContext
from hydrocli.stages.physics import plant_params
from hydrocli.stages.tune.params import Params, Scenario
from hydrocli.stages.tune.steps import num_den, segments

__all__ = ["SLACK", "settling_limit", "noise_bands", "linearisations", "loop_checks"]

#: Relative slack on the noise-gain and effort limits: the optimised PID sits on them to the
#: optimiser's numerical precision (measured 3e-9 relative on the quick manifest).
SLACK = 0.01


def settling_limit(params: Params, ctx: StageContext) -> tuple[float, str]:
    """The longest settling time allowed [s] and how it was set (given, or periods of the
    bench's slowest hydraulic mode)."""
    lim = params.limits
    if lim.settling_time_max is not None:
        return float(lim.settling_time_max), "given"
    m = from_physical(plant_params(ctx.bench, ctx.inputs), valve_lag=True)
    w_v = 1.0 / m.tau_v if m.tau_v > 0 else math.inf
    w = min(m.omega_h, w_v)
    what = (
        f"hydraulic natural period 2 pi / omega_h (omega_h {m.omega_h:.4g} rad/s)"
        if w == m.omega_h
        else f"spool period 2 pi tau_v (tau_v {m.tau_v * 1e3:.3g} ms, slower than omega_h "
        f"{m.omega_h:.4g} rad/s)"
    )
    period = 2.0 * math.pi / w
    return lim.settling_periods * period, (
        f"{lim.settling_periods:g} x the bench's {what} = {period * 1e3:.3g} ms"
    )


def noise_bands(
    params: Params, metrics: dict[str, Any], sims: dict[str, list[dict]], inputs: list[tuple]
) -> None:
    """Add ``settling_band`` (fraction of the step) and ``settling_time`` [s] to every segment.

    Without noise the band is 2 % and ``settling_time`` is ``settling_time_2``; with noise it is
    ``max(2 %, k sigma / step)``, sigma the output's scatter over the record's end (at most the
    injected noise's std, so a loop that oscillates is not given a wider band), and
    ``settling_time_2`` is dropped (NaN) when the 2 % band is one the noise crosses.
    """
    k = params.limits.noise_band_sigmas
    for i, sc in enumerate(params.scenarios):
        noise = inputs[i][1]
        for name, segs in metrics[sc.name].items():
            sim = sims[name][i]
            for seg, m in segs.items():
                if noise is None:
                    m["settling_band"] = settling.BASE_BAND
                    m["settling_time"] = m["settling_time_2"]
                    continue
                a, b = _segment(sc, seg, sim["t"].size, float(sim["t"][1] - sim["t"][0]))
                sigma = min(settling.noise_sigma(sim["y"][a:b]), float(np.std(noise)))
                w = settling.band(m["yf"] - m["y0"], sigma, k)
                m["settling_band"] = w
                m["settling_time"] = settling.band_settling(
                    sim["t"][a:b], sim["y"][a:b], m["y0"], m["yf"], w
                )
                if w > settling.BASE_BAND:
                    m["settling_time_2"] = math.nan


def _segment(sc: Scenario, seg: str, n: int, ts: float) -> tuple[int, int]:
    if sc.change_at is None:
        return 0, n
    k = int(round(sc.change_at / ts))
    return (k, n) if seg == "after_change" else (0, k)


def _simulated(ctx: StageContext) -> bool:
    """Is the bench's linearisation the truth (no imported record behind the model)?"""
    results = getattr(ctx.inputs.get("identify"), "results", None) or {}
    return (results.get("experiment") or {}).get("source", "simulated") == "simulated"


def linearisations(
    params: Params, ctx: StageContext, volts: list[float]
) -> list[control.TransferFunction]:
    """The bench's linearisation (spool lag kept) at each scenario's final load (``volts``: its
    final reference [sensor V])."""
    p = plant_params(ctx.bench, ctx.inputs)
    K_fF = ctx.bench.sensor.gain
    return [
        from_physical(p, p_L=min(abs(v) / K_fF, 0.95 * p.A_p * p.p_relief) / p.A_p,
                      valve_lag=True).tf()
        for v in volts
    ]  # fmt: skip


def _gain_sets(name: str, c: Any, exported: Any, sims: list[dict]) -> list[tuple]:
    """The fixed gains to take margins at: a PID's own; a BP-PID's initial and exported
    gains, and per scenario its final and its most aggressive (largest |C(z = -1)|) ones."""
    if not isinstance(c, BPPID):
        return [tuple(c.gains)]
    sets = [tuple(c.gains), tuple(exported.gains)]
    a = c.alpha
    for s in sims:
        g = np.asarray(s["gains"], dtype=float)
        hf = g[:, 0] + g[:, 1] / 2 + 2 * g[:, 2] * (1 - a) / (1 + a)  # design.hf_gain per row
        for row in (g[-1], g[int(np.argmax(hf))]):
            sets.append(tuple(float(x) for x in row))
    return list(dict.fromkeys(sets))


def _frozen(c: Any, gains: tuple) -> PID:
    kp, ki, kd = gains
    return PID(kp, ki, kd, c.sample_time, c.output_limit, c.derivative_filter, c.delay)


def _worst_margins(
    plants: list[Any], labels: list[str], c: Any, sets: list[tuple]
) -> dict[str, Any]:
    """Least gain and phase margin over the plants and gain sets; None where unstable."""
    gm, pm, where = math.inf, math.inf, ""
    for j, plant in zip(labels, plants, strict=True):
        for g in sets:
            m = loop_margins(plant, _frozen(c, g))
            if not m["stable"]:
                return {"gain_margin_db": None, "phase_margin_deg": None, "stable": False,
                        "where": f"{j}, gains {_g(g)}"}  # fmt: skip
            g_db = m["gain_margin_db"] if m["gain_margin_db"] is not None else math.inf
            p_deg = m["phase_margin_deg"] if m["phase_margin_deg"] is not None else math.inf
            if g_db < gm or p_deg < pm:
                where = f"{j}, gains {_g(g)}"
            gm, pm = min(gm, g_db), min(pm, p_deg)
    return {"gain_margin_db": gm, "phase_margin_deg": pm, "stable": True, "where": where}


def _g(g: tuple) -> str:
    return "(" + ", ".join(f"{x:.3g}" for x in g) + ")"


def _run_on(plants: list[tuple], c: Any, inputs: list[tuple], ts: float) -> list[dict]:
    """Every scenario from rest, each on its own sampled plant."""
    c = c.copy() if isinstance(c, BPPID) else c
    c.reset()
    n = inputs[0][0].size
    r = np.array([x[0] for x in inputs])
    noise = np.array([np.zeros(n) if x[1] is None else x[1] for x in inputs])
    out = kernels.simulate_batch(plants, c, r, noise, changes=[x[2] for x in inputs])
    t = np.arange(n) * ts
    return [{"t": t, "r": r[i], "y": out["y"][i], "u": out["u"][i]} for i in range(len(inputs))]


def _lengths(params: Params) -> dict[str, float]:
    """Seconds of record each scenario's segments have (``<scenario>[ after_change]``)."""
    out = {}
    for sc in params.scenarios:
        if sc.change_at is None:
            out[sc.name] = params.duration
        else:
            out[sc.name] = sc.change_at
            out[f"{sc.name} after_change"] = params.duration - sc.change_at
    return out


def _slowest(
    metrics: dict[str, Any], name: str, lengths: dict[str, float], t_max: float
) -> tuple[float, str, dict[str, float], list[str]]:
    """The slowest settling over scenarios and segments (NaN first), where, every one, and
    the unsettled segments too short to judge (their record ends before the limit would)."""
    per = {
        (sc if seg == "step" else f"{sc} {seg}"): float(m["settling_time"])
        for sc, by in metrics.items()
        for seg, m in by[name].items()
    }
    short = [k for k, v in per.items() if math.isnan(v) and lengths[k] * (1 - TAIL) < t_max]
    judged = {k: v for k, v in per.items() if k not in short}
    if not judged:
        return math.nan, "", per, short
    where = max(judged, key=lambda k: math.inf if math.isnan(judged[k]) else judged[k])
    return judged[where], where, per, short


def _cause(name: str, plant: str, on_model_ok: bool) -> str:
    """Where a failed loop check comes from, in the convention's words."""
    if plant == "linearised" and on_model_ok:
        return "model limits"  # fine on the model, not on the bench's physics
    return "manifest assumption" if name == "pid" else "hydrocli choice"


def _why(name: str, plant: str, on_model_ok: bool) -> str:
    if plant == "linearised" and on_model_ok:
        return "tune's model does not predict the bench here (see identify's audit)"
    if name == "pid":
        return "the manifest's gains do not suit this bench"
    if name == "optimised":
        return "the optimiser designs on the first scenario's step only (stages.tune.optimiser)"
    return "its gain ranges and online learning take it there (stages.tune.bppid)"


def _plant_checks(
    name: str, plant: str, slow: tuple, margins: dict, t_max: float, lim: Any, ok: dict
) -> list[dict[str, Any]]:
    """Settling, gain and phase margin of one controller on one plant."""
    sfx = "" if plant == "model" else "_linearised"
    on = "tune's model" if plant == "model" else "the bench's linearisation at each load"
    value, where, per, short = slow
    unsettled = [k for k, v in per.items() if math.isnan(v) and k not in short]
    found = (
        f"does not settle in {', '.join(unsettled)}"
        if unsettled
        else f"settles in {value:.3g} s at the slowest ({where})"
        if where
        else "has no record long enough to judge"
    )
    if short:
        found += f" (not judged, record shorter than the limit: {', '.join(short)})"
    gm, pm = margins["gain_margin_db"], margins["phase_margin_deg"]
    unstable = "" if margins["stable"] else f"closed loop unstable ({margins['where']}); "
    out = []
    for key, v, limit, unit, kind, text in (
        ("settling", value, t_max, "s", "<=",
         f"{name} on {on} {found}; allowed {t_max:.3g} s"),
        ("gain_margin", math.nan if gm is None else gm, lim.gain_margin_min, "dB", ">=",
         f"{name} on {on}: {unstable}least gain margin {_num(gm)} dB; needed "
         f"{lim.gain_margin_min:g} dB"),
        ("phase_margin", math.nan if pm is None else pm, lim.phase_margin_min, "deg", ">=",
         f"{name} on {on}: {unstable}least phase margin {_num(pm)} deg; needed "
         f"{lim.phase_margin_min:g} deg"),
    ):  # fmt: skip
        c = check(f"{name}_{key}{sfx}", v, limit, unit, kind, "")
        if plant == "model":
            ok[key] = c["passed"]
        if not c["passed"]:
            text += f" -- {_why(name, plant, ok.get(key, False))}"
        c["message"] = text
        c["cause"] = _cause(name, plant, ok.get(key, False))
        out.append(c)
    return out


def _num(x: Any) -> str:
    return "-" if x is None else ("inf" if x == math.inf else f"{x:.3g}")


def _limit_checks(
    name: str, c: Any, sets: list[tuple], sim0: dict, tf: Any, limits: dict[str, Any]
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Noise gain (worst gain set) and peak effort on the design step, against the limits."""
    ng = max(noise_gain(tf, _frozen(c, g)) for g in sets)
    peak = float(np.max(np.abs(sim0["u"])))
    values = {"noise_gain": ng, "effort": peak}
    # the optimised PID sits on its constraints to the optimiser's numerical precision
    basis = limits.get("basis", {})
    out = []
    for key, limit_key, unit, what in (
        ("noise_gain", "noise_gain_max", "V/V", "sensor-noise gain (RMS u / RMS noise)"),
        ("effort", "effort_max", "V", "peak |u| on the design step"),
    ):
        limit = limits.get(limit_key)
        if limit is None or (name == "pid" and basis.get(limit_key, "given") != "given"):
            continue  # the PID the limit is derived from would pass by construction
        v, allowed = values[key], float(limit) * (1.0 + SLACK)
        worst = isinstance(c, BPPID) and key == "noise_gain"
        gains = " (worst over its gain sets)" if worst else ""
        ck = check(
            f"{name}_{key}", v, allowed, unit, "<=",
            f"{name}: {what} {v:.3g} {unit}{gains}; allowed {float(limit):.3g} {unit} "
            f"({basis.get(limit_key, 'given')}) + {100 * SLACK:g} %",
        )  # fmt: skip
        if not ck["passed"]:
            ck["message"] += (
                " -- the BP-PID's gain ranges let it exceed what the optimised PID is held to"
                if isinstance(c, BPPID)
                else " -- the controller exceeds the stated limit"
            )
        ck["cause"] = "manifest assumption" if name == "pid" else "hydrocli choice"
        out.append(ck)
    return values, out


def _on_linearisation(
    params: Params, ctx: StageContext, ctrls: dict[str, Any], inputs: list[tuple], ts: float
) -> tuple[list[Any], dict[str, Any], list[dict[str, Any]]]:
    """Every controller on every scenario, each on the linearisation at its load."""
    volts = [float(x[0][-1]) for x in inputs]
    tfs = linearisations(params, ctx, volts)
    lin_inputs = [
        (r, nz, None if ch is None else (ch[0], discretise_plant(sc.change_gain * L, ts)))
        for (r, nz, ch), sc, L in zip(inputs, params.scenarios, tfs, strict=True)
    ]
    plants = [discretise_plant(L, ts) for L in tfs]
    sims = {name: _run_on(plants, c, lin_inputs, ts) for name, c in ctrls.items()}
    metrics = {
        sc.name: {name: segments(sc, sims[name][i], ts) for name in ctrls}
        for i, sc in enumerate(params.scenarios)
    }
    noise_bands(params, metrics, sims, lin_inputs)
    K = ctx.bench.sensor.gain
    info = [
        {"scenario": sc.name, "force": v / K, **num_den(L)}
        for sc, v, L in zip(params.scenarios, volts, tfs, strict=True)
    ]
    return tfs, metrics, info


def loop_checks(
    params: Params,
    ctx: StageContext,
    ctrls: dict[str, Any],
    exported: dict[str, Any],
    sims: dict[str, list[dict]],
    metrics: dict[str, Any],
    inputs: list[tuple],
    tf: Any,
    ts: float,
    limits: dict[str, Any],
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Tune's checks of its loops and what they measured (``results["loop"]``, documented in
    :mod:`hydrocli.stages.tune.results`).

    ``metrics`` (on tune's model) gains ``settling_band`` and ``settling_time``
    (:func:`noise_bands`); ``limits`` are the optimiser's resolved constraints.
    """
    noise_bands(params, metrics, sims, inputs)
    t_max, t_basis = settling_limit(params, ctx)
    lim = params.limits
    loop = _loop_header(params, ctx, limits, t_max, t_basis)
    plants: dict[str, tuple[list[Any], dict[str, Any]]] = {"model": ([tf], metrics)}
    labels = {"model": ["tune's model"], "linearised": [sc.name for sc in params.scenarios]}
    if loop["linearised"]:
        tfs, lin_metrics, loop["linearisations"] = _on_linearisation(params, ctx, ctrls, inputs, ts)
        plants["linearised"] = (tfs, lin_metrics)
    checks: list[dict[str, Any]] = []
    for name, c in ctrls.items():
        sets = _gain_sets(name, c, exported[name], sims[name])
        entry: dict[str, Any] = {"gain_sets": [list(g) for g in sets]}
        ok: dict[str, bool] = {}
        for key, (tfs_k, mets) in plants.items():
            slow = _slowest(mets, name, _lengths(params), t_max)
            margins = _worst_margins(tfs_k, labels[key], c, sets)
            entry[key] = {"settling": slow[2], "margins": margins}
            checks += _plant_checks(name, key, slow, margins, t_max, lim, ok)
        values, found = _limit_checks(name, c, sets, sims[name][0], tf, limits)
        entry.update(values)
        checks += found
        loop["controllers"][name] = entry
    return loop, checks


def _loop_header(
    params: Params, ctx: StageContext, limits: dict[str, Any], t_max: float, t_basis: str
) -> dict[str, Any]:
    """``results["loop"]`` before the controllers: the limits, whether the linearisation is
    checked, and identify's validated band [rad/s]."""
    lim = params.limits
    results = getattr(ctx.inputs.get("identify"), "results", None) or {}
    band = (results.get("audit") or {}).get("band") or {}
    return {
        "limits": {
            "settling_time_max": t_max,
            "settling_time_max_basis": t_basis,
            "gain_margin_min": lim.gain_margin_min,
            "phase_margin_min": lim.phase_margin_min,
            "noise_band_sigmas": lim.noise_band_sigmas,
            "noise_gain_max": limits.get("noise_gain_max"),
            "effort_max": limits.get("effort_max"),
        },
        "linearised": _simulated(ctx),
        "validated_band": [band["low"], band["high"]] if "low" in band else None,
        "controllers": {},
    }
