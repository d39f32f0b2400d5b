"""Does the bench behave as tune predicted?  Predictions and the bench stage's checks.

For each controller the bench ran, tune's model (the identify artefact's, or the bench's
linearised physics, whichever tune used; stored in the tune artefact) is simulated on the same
force profile, with the same controller from rest (as the bench starts it: tune's exported
controller, before a learning BP-PID's bench run changes its weights), at the same sample
time: the linear prediction of what the bench should show.  The same profile through the bench's own
linearisation at the step's final load (spool lag included) is reported beside it, so a
disagreement can be placed: identified model vs linearisation (identification), linearisation
vs bench (nonlinearity: valve flow with pressure, saturation, the operating point).

Checks (:func:`hydrocli.outputs.check`):

``<controller>_interlock``
    the run ended without an interlock trip (a trip is a failed check, never green);
``<controller>_overshoot_vs_tune``
    |bench first-step overshoot - predicted| <= ``overshoot_tolerance`` points.
"""

from __future__ import annotations

import math
from typing import Any

import control
import numpy as np

from hydrocli.control.closed_loop import simulate_loop
from hydrocli.control.metrics import step_metrics
from hydrocli.control.store import from_settings, settings_of
from hydrocli.outputs import check
from hydrocli.plant.linear import from_physical
from hydrocli.stages.base import StageContext
from hydrocli.stages.physics import plant_params

__all__ = ["predictions", "predictions_of", "checks"]


def _copy(ctrl: Any) -> Any:

    return from_settings(settings_of(ctrl))


def _tune_model(tune: Any) -> Any:

    m = tune.results["model"]
    return control.tf(np.asarray(m["num"], dtype=float), np.asarray(m["den"], dtype=float))


def _linearised(ctx: StageContext, force: float) -> Any:

    p = plant_params(ctx.bench, ctx.inputs)
    return from_physical(p, p_L=force / p.A_p, valve_lag=True).tf()


def _first_step(y: np.ndarray, u: np.ndarray, command: np.ndarray, starts: np.ndarray, ts: float):

    a = int(starts[1])
    b = int(starts[2]) if len(starts) > 2 else command.size
    t = np.arange(command.size) * ts
    return step_metrics(
        t[a:b], y[a:b], r=float(command[a]), y0=float(command[a - 1]), u=u[a:b]
    ).as_dict()


def predictions_of(
    tune: Any, controllers: dict[str, Any], command: np.ndarray, starts: np.ndarray, ctx: Any
) -> dict[str, dict[str, Any]] | None:
    """:func:`predictions`, or None without a tune artefact holding its model.

    Call it before the bench runs the controllers: an online-learning BP-PID's run changes its
    weights in place, and the prediction is of the controller the bench starts with (the one
    tune exported), not of the network the bench run has left behind.

    Parameters
    ----------
    tune : hydrocli.artefacts.Artefact or None
        The tune artefact.
    controllers : dict
        Name -> controller as the bench will start it (copied; not changed).
    command : numpy.ndarray
        The bench's force profile per sample [N].
    starts : numpy.ndarray
        First sample of each segment.
    ctx : hydrocli.stages.base.StageContext
        The bench (sensor gain, linearisation).

    Returns
    -------
    dict or None
    """
    if tune is None or "model" not in getattr(tune, "results", {}):
        return None
    return predictions(tune, controllers, command, starts, ctx)


def predictions(
    tune: Any,
    controllers: dict[str, Any],
    command: np.ndarray,
    starts: np.ndarray,
    ctx: StageContext,
) -> dict[str, dict[str, Any]]:
    """First-step metrics predicted by tune's model and by the bench's linearisation.

    Parameters
    ----------
    tune : hydrocli.artefacts.Artefact
        The tune artefact (``results["model"]``: num, den, source).
    controllers : dict
        Name -> controller as the bench will start it (copied; not changed).
    command : numpy.ndarray
        The bench's force profile per sample [N].
    starts : numpy.ndarray
        First sample of each segment.
    ctx : hydrocli.stages.base.StageContext
        The bench (sensor gain, linearisation).

    Returns
    -------
    dict
        Controller -> ``model`` (tune's model: ``source`` and step metrics) and
        ``linearised`` (the bench's linearisation at the first step's final load).
    """

    K_fF = ctx.bench.sensor.gain
    r = command * K_fF
    plants = {
        "model": _tune_model(tune),
        "linearised": _linearised(ctx, float(command[starts[1]])),
    }
    out: dict[str, dict[str, Any]] = {}
    for name, ctrl in controllers.items():
        ts = float(ctrl.sample_time)
        out[name] = {}
        for key, plant in plants.items():
            sim = simulate_loop(plant, _copy(ctrl), r, ts)
            if not np.all(np.isfinite(sim["y"])):
                out[name][key] = {"overshoot": math.nan, "settling_time_2": math.nan}
                continue
            out[name][key] = _first_step(sim["y"] / K_fF, sim["u"], command, starts, ts)
        out[name]["model"]["source"] = tune.results["model"].get("source", "")
    return out


def checks(
    per: dict[str, Any], predicted: dict[str, Any] | None, params: Any
) -> list[dict[str, Any]]:
    """The bench stage's checks: no interlock trip, overshoot as tune predicted.

    Parameters
    ----------
    per : dict
        Controller -> the bench's summary (``tripped`` when an interlock stopped it).
    predicted : dict or None
        What :func:`predictions` returned (None without a tune artefact: no comparison).
    params : hydrocli.stages.bench.Params
        ``overshoot_tolerance`` [percentage points], ``clock_rate_tolerance`` [%].

    Returns
    -------
    list of dict
    """
    out = []
    for name, s in per.items():
        trip = s.get("tripped")
        out.append(
            check(
                f"{name}_interlock",
                1.0 if trip else 0.0,
                0.0,
                "trips",
                "<=",
                f"{name}: {trip}" if trip else f"{name}: ran the whole profile, no trip",
            )
        )
        for clock in (_device_rate(name, s, params), _host_rate(name, s, params)):
            if clock is not None:
                out.append(clock)
        if trip or predicted is None or name not in predicted:
            continue
        bench = (s.get("step") or {}).get("overshoot", math.nan)
        pred = predicted[name]["model"]["overshoot"]
        diff = abs(bench - pred) if math.isfinite(bench) and math.isfinite(pred) else math.nan
        lin = predicted[name]["linearised"]["overshoot"]
        out.append(
            check(
                f"{name}_overshoot_vs_tune",
                diff,
                params.overshoot_tolerance,
                "%",
                "<=",
                f"{name}: first-step overshoot {bench:.3g} % on the bench vs {pred:.3g} % "
                f"predicted by tune's {predicted[name]['model']['source']} model "
                f"({lin:.3g} % on the bench's linearisation); allowed difference "
                f"{params.overshoot_tolerance:g} points",
            )
        )
    return out


def _device_rate(name: str, s: dict[str, Any], params: Any) -> dict[str, Any] | None:
    """The device's mean period from its stamps (first to last: a device that catches up in
    bursts has a short median but keeps its rate) against the configured one (runs that
    record host timing only: the as-fast-as-possible simulator stamps the ideal schedule)."""
    timing = s.get("timing") or {}
    if "device_period_mean" not in timing:
        return None
    nominal = 1.0 / timing["rate"]
    err = 100.0 * abs(timing["device_period_mean"] / nominal - 1.0)
    return check(
        f"{name}_device_rate",
        err,
        params.clock_rate_tolerance,
        "%",
        "<=",
        f"{name}: the device's mean period {timing['device_period_mean'] * 1e3:.4g} ms is "
        f"{err:.2g} % from the configured {nominal * 1e3:.4g} ms (jitter p99 "
        f"{timing['device_jitter_p99'] * 1e3:.3g} ms, max {timing['device_jitter_max'] * 1e3:.3g} "
        f"ms); allowed {params.clock_rate_tolerance:g} %",
    )


def _host_rate(name: str, s: dict[str, Any], params: Any) -> dict[str, Any] | None:
    """The rate the host's own clock measured (a slow crystal times the device's stamps too,
    so only the host sees it) against the configured one: allowed the clock tolerance plus
    what the host's arrival jitter resolves over the run (2 x its p99 period spread)."""
    timing = s.get("timing") or {}
    if "host_rate" not in timing or timing.get("samples", 0) < 3:
        return None
    rate = timing["rate"]
    span = (timing["samples"] - 1) / timing["host_rate"]
    resolution = 100.0 * 2.0 * abs(timing["period_p99"] - 1.0 / rate) / span
    allowed = params.clock_rate_tolerance + resolution
    err = 100.0 * abs(timing["host_rate"] / rate - 1.0)
    return check(
        f"{name}_host_rate",
        err,
        allowed,
        "%",
        "<=",
        f"{name}: the host's clock measured {timing['host_rate']:.5g} Hz, {err:.2g} % from the "
        f"configured {rate:g} Hz; allowed {allowed:.2g} % ({params.clock_rate_tolerance:g} % "
        f"and {resolution:.2g} % the host's timing resolves over {span:.3g} s)",
    )
