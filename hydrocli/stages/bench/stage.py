"""The ``bench`` stage's computation and its :class:`~hydrocli.stages.base.Stage`; what it does
and what it writes: :mod:`hydrocli.stages.bench`."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from hydrocli.control.metrics import step_metrics
from hydrocli.control.pid import PID
from hydrocli.control.store import load_controllers
from hydrocli.daq import protocol as P
from hydrocli.daq.loop import COLUMNS, Interlocks, run_loop, samples_kept
from hydrocli.daq.recording import BackgroundSink, NullSink, timing_stats
from hydrocli.daq.serial_target import device_run_refusal
from hydrocli.errors import DAQError, HydroError, InterlockTrip, StageError
from hydrocli.outputs import checks_failed
from hydrocli.stages import settling
from hydrocli.stages.base import Dataset, Stage, StageContext, StageOutput
from hydrocli.stages.bench import consistency
from hydrocli.stages.bench.figures import figures
from hydrocli.stages.bench.params import REQUIRES, Params, Step
from hydrocli.stages.bench.report import REPORT
from hydrocli.stages.bench.results import RESULT_KEYS
from hydrocli.stages.bench.summary import summary_markdown
from hydrocli.stages.physics import record_controller, reference_force

__all__ = [
    "STAGE",
    "REQUIRES",
    "Step",
    "Params",
    "command_profile",
    "run",
    "figures",
    "summary_markdown",
]


# --------------------------------------------------------------------------- run
def command_profile(
    profile: tuple[Step, ...], period: float, reference: float = math.nan
) -> tuple[np.ndarray, np.ndarray]:
    """Force command per sample [N] and each segment's first sample; ``reference`` [N] is
    what the segments given as a fraction are of."""
    counts = [max(1, round(s.duration / period)) for s in profile]
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(int)
    levels = [s.force if s.force is not None else (s.fraction or 0.0) * reference for s in profile]
    if not np.all(np.isfinite(levels)):
        raise ValueError("a segment given as a fraction needs the reference force")
    return np.repeat(levels, counts).astype(float), starts


def run(params: Params, ctx: StageContext) -> StageOutput:
    """Run each tuned controller in closed loop on the bench target and summarise the steps.

    ``ctx.target`` comes unopened (this opens and closes it); ``ctx.recorder``, if given, makes
    the recording written while the runs go.  An interlock trip or a link fault raises
    :class:`~hydrocli.errors.HydroError` with the valve safe and the recording closed
    ``aborted``; on the simulator a trip is a failed check instead.
    """
    controllers = _controllers(params, ctx)
    period = _period(params, controllers)
    command, starts = command_profile(
        params.profile, period, reference_force(ctx.bench, ctx.inputs)
    )
    # predicted before the runs: a learning BP-PID changes its weights in place as it runs
    found = consistency.predictions_of(ctx.inputs.get("tune"), controllers, command, starts, ctx)
    predicted, series = found if found is not None else (None, {})
    target = ctx.target
    if target is None:
        raise StageError("bench: no target given (the runner builds it: hydrocli.sources)")
    scenario = _Scenario(params, ctx, target, command, starts, period)
    datasets, per = _run_scenario(scenario, controllers)
    results: dict[str, Any] = {
        "target": target.name,
        "identity": target.identity,
        "rate": 1.0 / period,
        "samples_per_run": int(command.size),
        "profile_forces": [float(command[i]) for i in starts],
        "force_limit": scenario.lock.force_limit,
        "controllers": per,
        "table": _table(per),
    }
    if predicted is not None:
        consistency.on_band(predicted, series, per, command, starts, period)
        results["predicted"] = predicted
        results["versus"] = consistency.versus_table(per, predicted)
        datasets.update(_predicted_datasets(series, per))
    results["checks"] = consistency.checks(per, predicted, params)
    results["checks_failed"] = checks_failed(results["checks"])
    return record_controller(StageOutput(datasets, results), ctx)


@dataclasses.dataclass
class _Scenario:
    """What every controller of one bench session runs under: target, profile, limits."""

    params: Params
    ctx: StageContext
    target: Any
    command: np.ndarray
    starts: np.ndarray
    period: float

    def __post_init__(self) -> None:
        self.cfg = _configure(self.params, self.ctx, self.period)
        self.lock = _interlocks(self.params, self.ctx, self.period)


def _run_scenario(
    s: _Scenario, controllers: dict[str, Any]
) -> tuple[dict[str, Dataset], dict[str, Any]]:
    """Open the target and run every controller on the profile in turn; the recorded
    columns and each controller's summary."""
    target = s.target
    sink: Any = NullSink()
    datasets: dict[str, Dataset] = {}
    per: dict[str, Any] = {}
    try:
        target.open()  # inside the try: a failed handshake still closes the port
        sink = _sink(s.ctx, target.name, target, s.period)
        _check_device_run(target, controllers, s.params, s.period, len(s.command))
        for name, ctrl in controllers.items():
            per[name], columns = _run_controller(s, name, ctrl, sink)
            datasets.update(columns)
            if "tripped" in per[name]:
                sink = NullSink()  # the recording ended 'aborted' with the reason
    except BaseException as exc:  # also Ctrl-C between runs or during the handshake
        _safe_state(exc, target, sink, per)
        raise
    finally:
        target.close()
    sink.close("complete")
    return datasets, per


def _run_controller(
    s: _Scenario, name: str, ctrl: Any, sink: Any
) -> tuple[dict[str, Any], dict[str, Dataset]]:
    """Arm the target, run the profile with one controller, stop; its summary and columns.

    On the simulator an interlock trip ends this controller's run only (its summary says
    ``tripped``); a real bench stops at a trip.
    """
    target, params, ctx = s.target, s.params, s.ctx
    if target.is_simulator:
        target.rng = ctx.rng("noise", name)
    on_device = _on_device(params, ctrl)
    loop = "device" if on_device else "host"
    _arm(target, s.cfg, params, ctrl, s.command, ctx.bench.sensor.gain, on_device)
    with ctx.progress(f"bench {name}", len(s.command)) as task:
        try:
            res = run_loop(
                target,
                None if on_device else ctrl,
                s.command,
                K_fF=ctx.bench.sensor.gain,
                interlocks=_supervising(s.lock, params) if on_device else s.lock,
                sink=sink,
                group=name,
                host_timing=target.records_real_hardware or params.realtime,
                block=params.flush_every,
                on_block=task.advance,
                device_run=on_device,
            )
        except InterlockTrip as exc:
            if not target.is_simulator:
                raise  # a real bench stops at a trip (a link fault is no check)
            return {"tripped": exc.message, "loop": loop}, {}
    target.stop()  # a trip after the run's last sample: reported, not fatal
    after = getattr(target, "after_run", "")
    columns = {
        f"{name}/{col}": Dataset(arr, COLUMNS[col][1], COLUMNS[col][2])
        for col, arr in res.data.items()
    }
    summary = _summary(
        res, s.command, s.starts, s.period, params, _noise(params, ctx), ctrl.output_limit
    )
    summary["loop"] = loop
    summary["period"] = s.period
    if after:
        summary["after_run"] = f"{name}: after its last sample, before STOP: {after}"
    return summary, columns


def _safe_state(exc: BaseException, target: Any, sink: Any, per: dict[str, Any]) -> None:
    """An aborted session: valve safe, the recording closed ``aborted`` with what it saved.

    A fault inside a run was handled by the loop (``exc.safe_state`` set); one between runs
    is raised here as a DAQError saying the same three things (reason, safe state, samples).
    """
    safe = target.safe()
    if isinstance(exc, HydroError) and exc.safe_state is not None:
        return  # the loop made the bench safe, closed the recording and said so
    reason = exc.message if isinstance(exc, HydroError) else f"{type(exc).__name__}"
    sink.close("aborted", f"{reason}; safe state: {safe}")
    if isinstance(exc, DAQError):
        saved = sum(int(v.get("timing", {}).get("samples", 0)) for v in per.values())
        raise DAQError(f"{reason}; safe state: {safe}; {samples_kept(saved, sink.where)}") from None


def _controllers(params: Params, ctx: StageContext) -> dict[str, Any]:
    """The controllers to run: tune's (or the manifest's PID), narrowed to ``controllers``."""
    tune = ctx.inputs.get("tune")
    if tune is None:
        found: dict[str, Any] = {"pid": PID.from_settings(ctx.controller)}
    else:
        found = dict(load_controllers(tune))
    if params.controllers is not None:
        missing = [c for c in params.controllers if c not in found]
        if missing:
            raise StageError(
                f"bench: controller(s) {', '.join(missing)} not in the tune "
                f"artefact (has: {', '.join(found)})"
            )
        found = {c: found[c] for c in params.controllers}
    return found


def _period(params: Params, controllers: dict[str, Any]) -> float:
    times = {round(float(c.sample_time), 12) for c in controllers.values()}
    if len(times) != 1:
        raise StageError(f"bench: controllers have different sample times {sorted(times)}")
    ts = times.pop()
    if params.rate is not None and not math.isclose(params.rate * ts, 1.0, rel_tol=1e-9):
        raise StageError(
            f"bench: rate {params.rate:g} Hz differs from the controllers' sample time "
            f"{ts:g} s (their per-sample gains hold at that rate only); tune at the bench "
            "rate (controller.sample_time) or drop stages.bench.rate"
        )
    return ts


def _configure(params: Params, ctx: StageContext, period: float) -> P.Configure:
    return P.Configure(
        rate=1.0 / period,
        channels=tuple(P.ALL_CHANNELS),
        force_limit=_force_limit(params, ctx),
        pressure_limit=_pressure_limit(params, ctx),
        valve_limit=params.valve_limit or ctx.bench.amplifier.supply_voltage,
        watchdog=params.watchdog,
    )


def _on_device(params: Params, ctrl: Any) -> bool:
    """Device-run for this controller: asked for and downloadable (an online-learning BP-PID
    stays host-run), on a DAQ or on the simulator (which then runs the emulator's loop)."""
    return params.loop == "device" and not getattr(ctrl, "learning", False)


def _arm(
    target: Any,
    cfg: P.Configure,
    params: Params,
    ctrl: Any,
    command: np.ndarray,
    sensor_gain: float,
    on_device: bool,
) -> None:
    """Configure and start the target for one run; device-run downloads the controller and
    the profile, under the longer supervisor watchdog (the host only supervises)."""
    if not on_device:
        target.configure(cfg)
        target.start()
        return
    target.configure(dataclasses.replace(cfg, watchdog=params.supervisor_watchdog))
    target.start_device_run(ctrl, command, sensor_gain)


def _check_device_run(
    target: Any, controllers: dict[str, Any], params: Params, period: float, ticks: int
) -> None:
    """Before any run: every controller that is to run on the DAQ can (its IDENT's
    capabilities, table and FIFO), so that a refusal never comes after other runs."""
    if target.is_simulator:
        return
    for name, ctrl in controllers.items():
        if _on_device(params, ctrl):
            why = device_run_refusal(target, ctrl, 1.0 / period, params.supervisor_watchdog, ticks)
            if why:
                raise DAQError(f"bench: {name}: {target.url}: {why}")


def _supervising(lock: Interlocks, params: Params) -> Interlocks:
    """Device-run: the device's buffer covers host stalls, so the host waits longer."""
    timeout = max(lock.sample_timeout, params.supervisor_watchdog)
    return dataclasses.replace(lock, sample_timeout=timeout)


def _force_limit(params: Params, ctx: StageContext) -> float:
    return params.force_limit or 1.05 * ctx.bench.sensor.range


def _pressure_limit(params: Params, ctx: StageContext) -> float:
    return params.pressure_limit or 1.5 * ctx.bench.relief.pressure


def _interlocks(params: Params, ctx: StageContext, period: float) -> Interlocks:
    # generous: a general-purpose OS can deschedule a process for tens of ms (measured up to
    # ~70 ms on an idle CI container); the device's own watchdog keeps the hardware safe
    timeout = params.sample_timeout or max(0.25, 10 * period)
    rng = ctx.bench.sensor.range
    return Interlocks(
        force_limit=_force_limit(params, ctx),
        pressure_limit=_pressure_limit(params, ctx),
        force_range=rng,
        sample_timeout=timeout,
        max_missed=params.max_missed,
        max_lost_fraction=params.max_lost_fraction,
        max_late_fraction=params.max_late_fraction,
        stuck_samples=params.stuck_samples or 2**62,
        stuck_error=0.02 * rng,
    )


def _sink(ctx: StageContext, kind: str, target: Any, period: float) -> Any:
    """The recording, written on a worker thread; in memory only without a recorder."""
    factory = ctx.recorder
    if factory is None:
        return NullSink()
    return BackgroundSink(
        factory({"target": kind, "identity": target.identity, "rate": 1.0 / period})
    )


def _noise(params: Params, ctx: StageContext) -> float:
    """The force sensor's stated noise std [N] (what the simulator adds)."""
    return float(ctx.bench.sensor.noise if params.force_noise is None else params.force_noise)


def _rest_noise(res: Any, starts: np.ndarray, stated: float) -> float:
    """The force reading's scatter at rest (the first segment) [N]; the stated noise when
    that segment is too short to measure (< 20 samples)."""
    sel = res.data["seq"] < starts[1]
    f = res.data["force"][sel]
    return settling.noise_sigma(f, tail=1.0) if f.size >= 20 else stated


def _summary(
    res: Any,
    command: np.ndarray,
    starts: np.ndarray,
    period: float,
    params: Params,
    stated_noise: float = 0.0,
    u_limit: float = math.inf,
) -> dict[str, Any]:
    """Per-level step metrics (settling on the noise-widened band), timing, link losses."""
    t, y, u = res.data["t"], res.data["force"], res.data["valve"]
    sigma = _rest_noise(res, starts, stated_noise)
    limit = min(params.valve_limit or math.inf, u_limit)
    levels = []
    bounds = [*starts.tolist(), command.size]
    for i in range(1, len(starts)):
        a, b = bounds[i], bounds[i + 1]
        sel = (res.data["seq"] >= a) & (res.data["seq"] < b)
        if sel.sum() < 3:
            continue
        y0, yf = float(command[a - 1]), float(command[a])
        m = step_metrics(t[sel], y[sel], r=yf, y0=y0, u=u[sel])
        w = settling.band(yf - y0, sigma, params.noise_band_sigmas)
        levels.append(
            {
                "from": y0,
                "to": yf,
                **m.as_dict(),
                "noise_sigma": sigma,
                "settling_band": w,
                "settling_time": settling.band_settling(t[sel], y[sel], y0, yf, w),
                "saturated": consistency.saturated(u[sel], limit),
            }
        )
    kp, ki, kd = (res.data[g] for g in ("kp", "ki", "kd"))
    return {
        "step": levels[0] if levels else {},
        "levels": levels,
        "timing": timing_stats(res.data, period),
        "missed": res.missed,
        "expected": res.expected,
        "lost_fraction": res.lost_fraction,
        "link_errors": res.link_errors,
        "final_gains": [float(kp[-1]), float(ki[-1]), float(kd[-1])],
    }


def _predicted_datasets(series: dict[str, Any], per: dict[str, Any]) -> dict[str, Dataset]:
    out = {}
    for name, by in series.items():
        if name not in per or per[name].get("tripped"):
            continue
        for key, y in by.items():
            what = "tune's model" if key == "model" else "the bench's linearisation"
            out[f"predicted/{name}/{key}"] = Dataset(
                np.asarray(y, dtype=float), "N", f"force predicted on {what} (same profile)"
            )
    return out


def _table(per: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for name, s in per.items():
        step = s.get("step") or {}
        rows.append(
            {
                "controller": name,
                "settling_time_2": step.get("settling_time_2"),
                "overshoot": step.get("overshoot"),
            }
        )
    return rows


STAGE = Stage(
    name="bench",
    params=Params,
    requires=REQUIRES,
    run=run,
    figures=figures,
    summary=summary_markdown,
    result_keys=RESULT_KEYS,
    report=REPORT,
    records=True,
    drives_target=True,
)
