"""Datagen's experiment from the bench: what the manifest leaves open, derived from the plant.

The bench's nonlinear simulator is linearised at the operating point of the experiment (the
supply pressure the runner set, at zero load pressure in open loop -- the valve excited around
its null -- or at the middle of the derived force band in closed loop), and
:func:`hydrocli.ident.design.design` turns its slowest time constant, loop crossover and static
gain into a record length, sample time, excitation hold and levels.  Whatever the manifest
states wins; ``results["record_rules"]`` says, for each, what was used and why, and the checks
compare the record actually made with the plant.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from hydrocli.control.pid import PID
from hydrocli.ident import design as ed
from hydrocli.outputs import check, checks_failed
from hydrocli.plant.linear import linearise
from hydrocli.plant.nonlinear import settled_supply_pressure
from hydrocli.plant.params import PlantParams
from hydrocli.stages.base import StageContext

__all__ = ["resolve", "record_checks"]


def _facts(plant: PlantParams, ctx: StageContext, force: float) -> ed.PlantFacts:
    p_s = float(settled_supply_pressure(plant, plant.p_relief))
    p_L = force / plant.A_p
    ss = linearise(plant, p_s, p_L)
    facts = ed.plant_facts(ss, PID.from_settings(ctx.controller))
    drop = max(p_s - abs(p_L), 1.0)
    small = ed.small_signal_command(
        plant.K_v * math.sqrt(drop / 2.0), plant.C_l + plant.C_tp, drop, plant.K_a / plant.i_n
    )
    return dataclasses.replace(facts, small_signal=small)


def _excitation_update(ex: Any, d: ed.Design, duration: float) -> dict:
    """The excitation's open fields filled from the design."""
    up: dict[str, Any] = {}
    if ex.low is None:
        up.update(low=d.low, high=d.high)
    kind = ex.kind
    if kind == "random_steps" and ex.n_steps is None:
        up["n_steps"] = max(1, int(round(duration / d.hold)))
    if kind in ("prbs", "gbn") and ex.hold is None:
        up["hold"] = d.hold
    hz = [b / (math.pi) for b in d.band]
    if kind == "chirp":
        up |= {k: v for k, v in (("f0", hz[0]), ("f1", hz[1])) if getattr(ex, k) is None}
    if kind == "multisine":
        up |= {k: v for k, v in (("f_min", hz[0]), ("f_max", hz[1])) if getattr(ex, k) is None}
    return up


def resolve(params: Any, plant: PlantParams, ctx: StageContext) -> tuple[Any, dict]:
    """``params`` with duration, sample time and the excitation's open fields from the bench.

    Parameters
    ----------
    params : hydrocli.stages.datagen.Params
        The stage's manifest keys.
    plant : PlantParams
        The bench's plant at the operating point (relief set).
    ctx : hydrocli.stages.base.StageContext
        Bench (sensor) and controller of the manifest.

    Returns
    -------
    params : hydrocli.stages.datagen.Params
        A copy with every derived value filled in.
    info : dict
        ``record_rules`` (each value: ``value``, ``source`` manifest/derived, ``rule``), the
        plant facts behind them and ``excitation_band`` (``low``/``high`` [rad/s]).
    """
    closed = params.configuration == "closed_loop"
    c, sensor = ctx.controller, ctx.bench.sensor
    args = (c.sample_time, sensor.range, sensor.gain, params.configuration, c.kp, c.output_limit)
    d = ed.design(_facts(plant, ctx, 0.0), *args)
    if closed:  # linearise where the closed loop will hold the force
        d = ed.design(_facts(plant, ctx, 0.5 * (d.low + d.high)), *args)
    duration = params.duration if params.duration is not None else d.duration
    dt = params.sample_time if params.sample_time is not None else d.sample_time
    ex = params.excitation
    up = _excitation_update(ex, d, duration)
    filled = params.model_copy(
        update={
            "duration": duration,
            "sample_time": dt,
            "excitation": ex.model_copy(update=up),
        }
    )
    rules = _rules(params, d, up)
    band = _band(filled.excitation, d, duration, dt)
    return filled, {"record_rules": rules, "excitation_band": band}


def _rules(params: Any, d: ed.Design, up: dict) -> dict:
    r = d.rules
    out: dict[str, Any] = {
        k: r[k]
        for k in ("crossover", "crossover_source", "slowest_time_constant", "resonance", "dc_gain")
    }
    for key, mine in (("duration", params.duration), ("sample_time", params.sample_time)):
        out[key] = (
            {**r[key], "source": "derived"}
            if mine is None
            else {"value": mine, "source": "manifest", "derived": r[key]["value"]}
        )
    out["hold"] = {**r["hold"], "source": "derived" if up else "manifest"}
    out["levels"] = (
        {**r["levels"], "source": "derived"}
        if "low" in up
        else {"source": "manifest", "derived": r["levels"]["value"]}
    )
    return out


def _band(ex: Any, d: ed.Design, duration: float, dt: float) -> dict:
    """The excitation's band [rad/s]: from its clock or its frequencies, under Nyquist."""
    nyquist = math.pi / dt
    if ex.kind == "random_steps":
        high = ed.hold_band_edge(duration / ex.n_steps)
    elif ex.kind in ("prbs", "gbn"):
        high = ed.hold_band_edge(ex.hold)
    elif ex.kind == "chirp":
        high = 2 * math.pi * ex.f1
    else:
        high = 2 * math.pi * ex.f_max
    return {
        "low": 2 * math.pi / duration,
        "high": float(min(high, nyquist)),
        "rule": "random steps / PRBS / GBN: -3 dB edge 2.78 / hold; chirp, multisine: "
        "the highest frequency; at most the Nyquist frequency; low edge one period "
        "in the record",
    }


def record_checks(params: Any, info: dict) -> dict:
    """Checks of the record against the plant (CHECKS_CONVENTION).

    Parameters
    ----------
    params : hydrocli.stages.datagen.Params
        The resolved keys (duration and sample time filled in).
    info : dict
        :func:`resolve`'s info.

    Returns
    -------
    dict
        ``checks`` and ``checks_failed``.
    """
    r, lim = info["record_rules"], params.checks
    tau, wc = r["slowest_time_constant"], r["crossover"]
    cover = params.duration / tau
    nyq = math.pi / params.sample_time / wc
    checks = [
        check(
            "record_covers_slowest_time_constant",
            cover,
            lim.min_record_factor,
            "tau",
            ">=",
            f"the {params.duration:g} s record spans {cover:.3g} x the plant's slowest time "
            f"constant {tau:.3g} s (a record of {lim.min_record_factor * tau:.4g} s would see "
            "its static gain)",
        ),
        check(
            "nyquist_above_crossover",
            nyq,
            lim.min_nyquist_factor,
            "x",
            ">=",
            f"Nyquist {math.pi / params.sample_time:.4g} rad/s is {nyq:.3g} x the loop "
            f"crossover {wc:.4g} rad/s on the bench's linearisation",
        ),
        _samples_check(params, lim.min_samples),
    ]
    if r.get("resonance") is not None:
        checks.append(_resonance_check(params, r["resonance"], lim.min_resonance_factor))
    return {"checks": checks, "checks_failed": checks_failed(checks)}


def _samples_check(params: Any, least: int) -> dict:
    n = int(round(params.duration / params.sample_time))
    return check(
        "record_has_enough_samples",
        n,
        least,
        "",
        ">=",
        f"the record holds {n} samples ({params.duration:g} s at {params.sample_time:g} s); "
        f"its estimation half then has about {n // 2}",
    )


def _resonance_check(params: Any, resonance: float, factor: float) -> dict:
    nyq = math.pi / params.sample_time
    return check(
        "nyquist_above_resonance",
        nyq / resonance,
        factor,
        "x",
        ">=",
        f"Nyquist {nyq:.4g} rad/s is {nyq / resonance:.3g} x the hydraulic resonance "
        f"{resonance:.4g} rad/s of the bench's linearisation"
        + (
            ""
            if nyq >= factor * resonance
            else ": the resonance and the loop's gain margin near it lie outside the data -- "
            "the margin identify reports there is the model's extrapolation"
        ),
    )
