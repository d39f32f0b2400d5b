"""Does the bench behave as tune predicted?  Predictions and the bench stage's checks.

Tune's model (stored in the tune artefact) is simulated on the bench's profile with the same
controller from rest (as the bench starts it, before a learning BP-PID's run changes its
weights), and so is the bench's own linearisation at the first step's final load.  A
disagreement is then placed: tune's model against the linearisation (identification: the
static gain when the DC gains differ by more than :data:`DC_RATIO`, else the dynamics;
``model limits``), the valve saturated longer on the bench than predicted (``bench design``),
or the bench against its own linearisation (unmodelled dynamics; ``model limits``).

Checks, per controller: no interlock trip; first-step settling time, overshoot and IAE within
their tolerances of tune's prediction (settling on the bench's band: 2 %, or wider where its
measured noise would cross it); the device's and the host's clock rate.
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
from hydrocli.stages import settling
from hydrocli.stages.base import StageContext
from hydrocli.stages.physics import plant_params

__all__ = [
    "METRICS",
    "UNITS",
    "saturated",
    "predictions",
    "predictions_of",
    "on_band",
    "versus_table",
    "checks",
]

#: Compared metrics: name -> (step-metrics key, relative difference?, what it is).
METRICS = {
    "settling": ("settling_time", True, "settling time"),
    "overshoot": ("overshoot", False, "overshoot"),
    "iae": ("iae", True, "IAE"),
}

#: Tune's model and the linearisation "agree on the static gain" within this ratio.
DC_RATIO = 1.25

#: Longer saturation on the bench than predicted, as a fraction of the step, that is named.
SATURATION_EXCESS = 0.05


def _copy(ctrl: Any) -> Any:
    return from_settings(settings_of(ctrl))


def _tune_model(tune: Any) -> Any:
    m = tune.results["model"]
    return control.tf(np.asarray(m["num"], dtype=float), np.asarray(m["den"], dtype=float))


def _linearised(ctx: StageContext, force: float) -> Any:
    p = plant_params(ctx.bench, ctx.inputs)
    return from_physical(p, p_L=force / p.A_p, valve_lag=True).tf()


def _first_step(
    y: np.ndarray,
    u: np.ndarray,
    command: np.ndarray,
    starts: np.ndarray,
    ts: float,
    limit: float = math.inf,
):
    """Step metrics (and saturated fraction) of the profile's first step."""
    a = int(starts[1])
    b = int(starts[2]) if len(starts) > 2 else command.size
    t = np.arange(command.size) * ts
    m = step_metrics(t[a:b], y[a:b], r=float(command[a]), y0=float(command[a - 1]), u=u[a:b])
    return {**m.as_dict(), "saturated": saturated(u[a:b], limit)}


def saturated(u: np.ndarray, limit: float) -> float:
    """Fraction of samples with the command ``u`` at its ``limit`` [V] (within 0.1 %)."""
    u = np.asarray(u, dtype=float)
    return float(np.mean(np.abs(u) >= 0.999 * limit)) if u.size and math.isfinite(limit) else 0.0


def _dc(tf: Any) -> float:
    with np.errstate(divide="ignore", invalid="ignore"):
        g = float(np.real(control.dcgain(tf)))
    return abs(g) if math.isfinite(g) else math.inf


def predictions_of(
    tune: Any, controllers: dict[str, Any], command: np.ndarray, starts: np.ndarray, ctx: Any
) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, np.ndarray]]] | None:
    """:func:`predictions`, or None without a tune artefact holding its model.

    Call it before the bench runs the controllers: an online-learning BP-PID's run changes its
    weights in place, and the prediction is of the controller the bench starts with.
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
) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, np.ndarray]]]:
    """First-step metrics predicted by tune's model and by the bench's linearisation.

    Per controller (copied, not changed) ``model`` and ``linearised``: step metrics, the
    ``saturated`` fraction and ``dc_gain`` [V/V]; and the predicted force over the whole
    profile [N] per plant.
    """

    K_fF = ctx.bench.sensor.gain
    r = command * K_fF
    plants = {
        "model": _tune_model(tune),
        "linearised": _linearised(ctx, float(command[starts[1]])),
    }
    dc = {k: _dc(p) for k, p in plants.items()}
    out: dict[str, dict[str, Any]] = {}
    series: dict[str, dict[str, np.ndarray]] = {}
    for name, ctrl in controllers.items():
        ts = float(ctrl.sample_time)
        out[name], series[name] = {}, {}
        for key, plant in plants.items():
            sim = simulate_loop(plant, _copy(ctrl), r, ts)
            y = sim["y"] / K_fF
            series[name][key] = y
            if not np.all(np.isfinite(y)):
                out[name][key] = {k: math.nan for k, _, _ in METRICS.values()}
                out[name][key].update(settling_time_2=math.nan, saturated=math.nan)
            else:
                limit = float(getattr(ctrl, "output_limit", math.inf))
                out[name][key] = _first_step(y, sim["u"], command, starts, ts, limit)
            out[name][key]["dc_gain"] = dc[key]
        out[name]["model"]["source"] = tune.results["model"].get("source", "")
    return out, series


def on_band(
    predicted: dict[str, Any],
    series: dict[str, dict[str, np.ndarray]],
    per: dict[str, Any],
    command: np.ndarray,
    starts: np.ndarray,
    period: float,
) -> None:
    """Add to each prediction its first-step ``settling_time`` [s] on the band the bench's
    first step was measured on (``settling_band``), in place."""
    a = int(starts[1])
    b = int(starts[2]) if len(starts) > 2 else command.size
    t = np.arange(command.size) * period
    for name, p in predicted.items():
        w = ((per.get(name) or {}).get("step") or {}).get("settling_band", settling.BASE_BAND)
        for key in ("model", "linearised"):
            y = series[name][key]
            p[key]["settling_band"] = w
            p[key]["settling_time"] = settling.band_settling(
                t[a:b], y[a:b], float(command[a - 1]), float(command[a]), w
            )


#: Unit of each compared metric.
UNITS = {"settling": "s", "overshoot": "%", "iae": "N s"}


def versus_table(per: dict[str, Any], predicted: dict[str, Any]) -> list[dict[str, Any]]:
    """Tune's prediction beside the bench, per controller and metric (first step); NaN where
    a loop does not settle or tripped."""
    rows = []
    for name, p in predicted.items():
        s = per.get(name) or {}
        step = {} if s.get("tripped") else (s.get("step") or {})
        for metric, (key, _, _) in METRICS.items():
            b = float(step.get(key, math.nan))
            m = float(p["model"].get(key, math.nan))
            rows.append(
                {
                    "controller": name,
                    "metric": metric,
                    "unit": UNITS[metric],
                    "predicted": m,
                    "linearised": float(p["linearised"].get(key, math.nan)),
                    "bench": b,
                    "difference": b - m,
                    "band": p["model"].get("settling_band") if metric == "settling" else None,
                }
            )
    return rows


def checks(
    per: dict[str, Any], predicted: dict[str, Any] | None, params: Any
) -> list[dict[str, Any]]:
    """The bench stage's checks: no interlock trip; settling, overshoot, IAE as predicted
    (without a tune artefact, ``predicted`` None: no comparison); the clock rates."""
    out = []
    for name, s in per.items():
        trip = s.get("tripped")
        c = check(
            f"{name}_interlock",
            1.0 if trip else 0.0,
            0.0,
            "trips",
            "<=",
            f"{name}: {trip}" if trip else f"{name}: ran the whole profile, no trip",
        )
        c["cause"] = "model limits"  # a loop tuned on the model drove the force past a limit
        out.append(c)
        for clock in (_device_rate(name, s, params), _host_rate(name, s, params)):
            if clock is not None:
                out.append(clock)
        if trip or predicted is None or name not in predicted:
            continue
        step = {**(s.get("step") or {}), "period": s.get("period", 0.0)}
        for metric in METRICS:
            out.append(_versus(name, metric, step, predicted[name], params))
    return out


def _difference(a: float, b: float, relative: bool, floor: float = 0.0) -> float:
    """|a - b| (relative: in % of b, at least ``floor``); NaN if one is not finite (one loop
    does not settle), 0 if neither is (they agree: tune's own settling check fails then)."""
    if not (math.isfinite(a) or math.isfinite(b)):
        return 0.0
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.nan
    return 100.0 * abs(a - b) / max(abs(b), floor) if relative else abs(a - b)


def _tolerance(metric: str, params: Any) -> float:
    return float(getattr(params, f"{metric}_tolerance"))


def _versus(
    name: str, metric: str, bench: dict[str, Any], pred: dict[str, Any], params: Any
) -> dict[str, Any]:
    """One bench-against-prediction check, its cause named when it fails."""
    key, relative, what = METRICS[metric]
    model, lin = pred["model"], pred["linearised"]
    b, m, li = (float(x.get(key, math.nan)) for x in (bench, model, lin))
    floor = 10 * float(bench.get("period", 0.0) or 0.0) if metric == "settling" else 0.0
    tol = _tolerance(metric, params)
    value = _difference(b, m, relative, floor)
    unit = "%"
    w = float(bench.get("settling_band", settling.BASE_BAND))
    band = f" on a {100 * w:.3g} % band" if metric == "settling" else ""
    digits = ".4g" if metric == "iae" else ".3g"

    def fmt(v: float) -> str:
        return f"{v:{digits}} {UNITS[metric]}"

    allowed = f"{tol:g} %" if relative else f"{tol:g} points"
    msg = (
        f"{name}: first-step {what}{band} {_or(b, fmt, 'not settled')} on the bench vs "
        f"{_or(m, fmt, 'not settled')} predicted by tune's {model.get('source', '')} model "
        f"({_or(li, fmt, 'not settled')} on the bench's linearisation); allowed difference "
        f"{allowed}"
    )
    if metric == "settling" and not (math.isfinite(b) or math.isfinite(m)):
        msg += " (neither settles: they agree; tune's settling check names the loop)"
    c = check(f"{name}_{metric}_vs_tune", value, tol, unit, "<=", msg)
    cause, why = _diagnose(b, m, li, relative, floor, bench, pred)
    if not c["passed"]:
        c["message"] += f" -- {why}"
    c["cause"] = cause
    return c


def _or(v: float, fmt: Any, nan: str) -> str:
    return fmt(v) if math.isfinite(v) else nan


def _rank(d: float) -> float:
    """A difference for ordering: NaN (one loop does not settle) is the largest."""
    return math.inf if math.isnan(d) else d


def _diagnose(
    b: float,
    m: float,
    li: float,
    relative: bool,
    floor: float,
    bench: dict[str, Any],
    pred: dict[str, Any],
) -> tuple[str, str]:
    """Where a bench-prediction difference comes from: (cause, the reason in words)."""
    d_ml = _difference(li, m, relative, floor)
    d_lb = _difference(b, li, relative, floor)
    dc_m, dc_l = pred["model"].get("dc_gain", math.nan), pred["linearised"].get("dc_gain", math.nan)
    sat_b = float(bench.get("saturated", 0.0) or 0.0)
    sat_l = float(pred["linearised"].get("saturated", 0.0) or 0.0)
    if _rank(d_ml) >= _rank(d_lb):  # tune's model is further from the truth than the bench is
        ratio = dc_m / dc_l if dc_l and math.isfinite(dc_l) else math.nan
        if not (1 / DC_RATIO <= ratio <= DC_RATIO):
            return "model limits", (
                f"model static gain: tune's model's DC gain {dc_m:.3g} V/V is {ratio:.3g} x "
                f"the linearisation's {dc_l:.3g} V/V, and the linearisation predicts the bench "
                "(the identification experiment did not reach the plant's slow poles)"
            )
        return "model limits", (
            "model dynamics: tune's model and the bench's linearisation differ (same static "
            "gain); the linearisation is the nearer prediction"
        )
    if sat_b - sat_l > SATURATION_EXCESS:
        return "bench design", (
            f"saturation: the valve command sat at its limit for {100 * sat_b:.0f} % of the "
            f"step on the bench against {100 * sat_l:.0f} % predicted"
        )
    return "model limits", (
        "unmodelled dynamics: the bench differs from its own linearisation (valve flow with "
        "load pressure, the operating point moving through the step)"
    )


def _device_rate(name: str, s: dict[str, Any], params: Any) -> dict[str, Any] | None:
    """The device's mean period from its stamps (first to last: a device that catches up in
    bursts has a short median but keeps its rate) against the configured one (runs that
    record host timing only: the as-fast-as-possible simulator stamps the ideal schedule)."""
    timing = s.get("timing") or {}
    if "device_period_mean" not in timing:
        return None
    nominal = 1.0 / timing["rate"]
    err = 100.0 * abs(timing["device_period_mean"] / nominal - 1.0)
    c = check(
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
    c["cause"] = "bench design"
    return c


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
    c = check(
        f"{name}_host_rate",
        err,
        allowed,
        "%",
        "<=",
        f"{name}: the host's clock measured {timing['host_rate']:.5g} Hz, {err:.2g} % from the "
        f"configured {rate:g} Hz; allowed {allowed:.2g} % ({params.clock_rate_tolerance:g} % "
        f"and {resolution:.2g} % the host's timing resolves over {span:.3g} s)",
    )
    c["cause"] = "bench design"
    return c
