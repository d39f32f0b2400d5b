"""The ``datagen`` stage's computation and its :class:`~hydrocli.stages.base.Stage`; what it does
and what it writes: :mod:`hydrocli.stages.datagen`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hydrocli import signals
from hydrocli.errors import InputError
from hydrocli.manifest import MAX_SAMPLES
from hydrocli.plant import nonlinear
from hydrocli.stages.base import Dataset, Stage, StageContext, StageOutput
from hydrocli.stages.datagen.design import record_checks, resolve
from hydrocli.stages.datagen.figures import figures
from hydrocli.stages.datagen.params import (
    REQUIRES,
    SAMPLE_PERIOD_MAX,
    SAMPLE_PERIOD_MIN,
    SAMPLE_PERIOD_RAW_MIN,
    Adc,
    Checks,
    Chirp,
    Gbn,
    ImportSpec,
    ImportUnits,
    Multisine,
    Params,
    Prbs,
    RandomSteps,
    _converts,
    _level,
)
from hydrocli.stages.datagen.report import REPORT
from hydrocli.stages.datagen.results import RESULT_KEYS
from hydrocli.stages.datagen.summary import summary_markdown
from hydrocli.stages.physics import pid_settings, plant_params, record_controller
from hydrocli.units import to_si

__all__ = [
    "STAGE",
    "RandomSteps",
    "Prbs",
    "Gbn",
    "Chirp",
    "Multisine",
    "Adc",
    "ImportUnits",
    "ImportSpec",
    "Params",
    "run",
    "decimation",
    "figures",
    "summary_markdown",
    "Checks",
]


# --------------------------------------------------------------------------- run
def run(params: Params, ctx: StageContext) -> StageOutput:
    """Simulate (or import, from the recording the runner read into ``ctx.files``) the
    identification record: ``t`` [s], ``u`` [V], ``y`` [N] and, simulated, ``y_true`` [N],
    ``p_s`` [Pa], ``x`` [m] and ``command`` [N or V]."""
    if params.import_ is not None:
        return _imported(params.import_, ctx)
    return _simulated(params, ctx)


def _excite(params: Any, t: np.ndarray, ctx: StageContext) -> np.ndarray:
    """The excitation of the resolved keys (every level and clock filled in)."""

    unit = "N" if params.configuration == "closed_loop" else "V"
    ex: Any = params.excitation
    low, high = _level(ex.low, unit, "low"), _level(ex.high, unit, "high")
    rng = ctx.rng("excitation")
    T = params.duration
    if ex.kind == "random_steps":
        return signals.random_steps(t, ex.n_steps, T, low, high, rng)
    if ex.kind == "prbs":
        return signals.prbs(t, ex.hold, low, high, ex.nbits)
    if ex.kind == "gbn":
        return signals.gbn(t, ex.hold, ex.p_switch, low, high, rng)
    if ex.kind == "chirp":
        return signals.chirp(t, ex.f0, ex.f1, T, low, high, ex.method)
    return signals.multisine(t, ex.f_min, ex.f_max, T, low, high, ex.n_lines, ex.phases, rng)


def _excitation_record(params: Any) -> dict:
    """The excitation's settings with its levels in SI (N closed loop, V open loop)."""
    unit = "N" if params.configuration == "closed_loop" else "V"
    rec = params.excitation.model_dump()
    rec.update(
        low=_level(rec["low"], unit, "low"), high=_level(rec["high"], unit, "high"), unit=unit
    )
    return rec


def decimation(sample_time: float, controller_time: float) -> int:
    """Controller samples per recording sample; InputError unless a whole number (>= 1)."""
    k = sample_time / controller_time
    if k < 1 - 1e-9 or abs(k - round(k)) > 1e-6 * k:
        raise InputError(
            f"stages.datagen.sample_time ({sample_time:g} s) must be an integer multiple of "
            f"controller.sample_time ({controller_time:g} s)"
        )
    return int(round(k))


def _simulated(params: Any, ctx: StageContext) -> StageOutput:

    plant = plant_params(ctx.bench, ctx.inputs)
    if params.supply_pressure is not None:
        plant = plant.with_(p_relief=params.supply_pressure)
    params, derived = resolve(params, plant, ctx)
    noise = ctx.bench.sensor.noise if params.noise_std is None else params.noise_std
    n = int(round(params.duration / params.sample_time))
    closed = params.configuration == "closed_loop"
    k = decimation(params.sample_time, ctx.controller.sample_time) if closed else 1
    ts_sim = params.sample_time / k
    t_sim = np.arange(n * k) * ts_sim
    excitation = _excite(params, t_sim, ctx)
    kw = dict(
        p_relief=params.supply_pressure,
        dt=params.integrator_step,
        noise_std=noise,
        rng=ctx.rng("noise"),
    )
    with ctx.progress("nonlinear plant", 1) as task:
        if closed:
            sim = nonlinear.simulate_closed_loop(
                plant, pid_settings(ctx.controller), excitation, **kw
            )
        else:
            sim = nonlinear.simulate_open_loop(plant, excitation, params.sample_time, **kw)
        task.advance(1)
    y_meas = sim.force_meas[0, ::k]
    if params.adc is not None:
        a = params.adc
        y_meas = signals.quantise(y_meas * plant.K_fF, a.bits, a.low, a.high) / plant.K_fF
    rec = {
        "t": np.arange(n) * params.sample_time,
        "u": signals.hold_mean(sim.u[0], k),
        "y": y_meas,
        "y_true": sim.force[0, ::k],
        "p_s": sim.p_s[0, ::k],
        "x": sim.x[0, ::k],
    }
    if closed:
        rec["command"] = signals.hold_mean(excitation, k)  # ZOH equivalent, as u
    h, _ = nonlinear.substeps(ts_sim, params.integrator_step)
    how = {
        "source": "simulated",
        "configuration": params.configuration,
        "loop": params.configuration,
        **derived,
        **record_checks(params, derived),
        "excitation": _excitation_record(params),
        "noise_std": noise,
        "adc": params.adc.model_dump() if params.adc else None,
        "supply_pressure": plant.p_relief
        if params.supply_pressure is None
        else params.supply_pressure,
        "simulation_sample_time": ts_sim,
        "controller_samples_per_record_sample": k,
        "integrator_step": h,
        "reachable": bool(np.all(sim.reachable)),
        "u_recording": "mean of the controller output over each recording interval"
        if k > 1
        else "controller output held over the interval",
    }
    return record_controller(
        StageOutput(_datasets(rec), _summary(rec, params.sample_time, how)), ctx
    )


def _imported(spec: ImportSpec, ctx: StageContext) -> StageOutput:

    recording = ctx.files.get(spec.file)  # read by the runner (hydrocli.sources)
    if recording is None:
        raise InputError(
            f"stages.datagen.import.file: {spec.file!r} was not handed to the stage "
            "(the runner reads it: hydrocli.sources.imported_files)"
        )
    path, cols = recording.path, recording.columns
    t = _column(cols, spec.time, path) * to_si(f"1 {spec.units.time}", "s")
    u = _column(cols, spec.input, path) * to_si(f"1 {spec.units.input}", "V")
    y = _force(_column(cols, spec.force, path), spec.units.force, ctx)
    cmd = (
        None
        if spec.command is None
        else _force(_column(cols, spec.command, path), spec.units.command, ctx)
    )
    _check_time(t, path, spec)
    dt_raw = np.diff(t)
    period = float(np.median(dt_raw))
    jitter = float(np.max(np.abs(dt_raw - period)) / period)
    resampled = False
    if jitter > spec.sampling_tolerance:
        if spec.resample is None:
            raise InputError(
                f"{path}: column {spec.time!r}: sampling is not uniform (period {period:g} s, "
                f"jitter {100 * jitter:.3g} % > {100 * spec.sampling_tolerance:g} %); set "
                "stages.datagen.import.resample to a sample time"
            )
    _check_length(t, path, spec)
    if spec.resample is not None:
        t, (u, y, cmd) = _resample(t, u, y, cmd, spec.resample)
        period, resampled = spec.resample, True
    t = t - t[0]  # the record starts at 0
    _check_plausible(y, spec, path, ctx)
    rec = {"t": t, "u": u, "y": y}
    if cmd is not None:
        rec["command"] = cmd
    declared = spec.configuration or ("closed_loop" if cmd is not None else None)
    how = {
        "source": "imported",
        "configuration": declared,
        "configuration_source": "declared"
        if spec.configuration
        else ("the command column" if cmd is not None else "not declared"),
        "file": spec.file,
        "sha256": recording.sha256,
        "columns": {
            "time": spec.time,
            "input": spec.input,
            "force": spec.force,
            "command": spec.command,
        },
        "units": spec.units.model_dump(),
        "resampled": resampled,
        "jitter": jitter,
    }
    return StageOutput(_datasets(rec), _summary(rec, period, how))


def _column(cols: dict[str, Any], name: str, path: Path) -> np.ndarray:

    if name not in cols:
        raise InputError(
            f"{path}: column {name!r} not found (columns: {', '.join(sorted(cols)) or 'none'})"
        )
    try:
        x = np.asarray(cols[name], dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{path}: column {name!r} is not numeric") from None
    bad = np.flatnonzero(~np.isfinite(x))
    if bad.size:
        raise InputError(
            f"{path}: column {name!r} has {bad.size} missing or non-finite value(s) "
            f"(first at data row {bad[0] + 1})"
        )
    if x.size < 20:
        raise InputError(f"{path}: column {name!r} has only {x.size} rows (need >= 20)")
    return x


def _force(x: np.ndarray, unit: str, ctx: StageContext) -> np.ndarray:
    if _converts(unit, "N"):
        return x * to_si(f"1 {unit}", "N")
    return x * to_si(f"1 {unit}", "V") / ctx.bench.sensor.gain  # sensor volts -> N


def _check_time(t: np.ndarray, path: Path, spec: ImportSpec) -> None:

    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        raise InputError(
            f"{path}: column {spec.time!r}: time is not strictly increasing "
            f"(data row {bad[0] + 2}: {t[bad[0] + 1]:g} after {t[bad[0]]:g})"
        )
    period = float(np.median(steps))
    low = SAMPLE_PERIOD_RAW_MIN if spec.resample is not None else SAMPLE_PERIOD_MIN
    if not low <= period <= SAMPLE_PERIOD_MAX:
        raise InputError(
            f"{path}: column {spec.time!r}: median sample period {period:g} s is implausible "
            f"for a force-servo record (expected {low:g} to {SAMPLE_PERIOD_MAX:g} s); check "
            f"stages.datagen.import.units.time ({spec.units.time!r})"
            + ("" if spec.resample is not None else " or set import.resample")
        )


def _check_length(t: np.ndarray, path: Path, spec: ImportSpec) -> None:
    """Refuse a record, as read or as resampled, longer than :data:`MAX_SAMPLES` samples
    (checked before the resampled grid is allocated)."""
    span = float(t[-1] - t[0])
    if spec.resample is None:
        samples, how = float(t.size), "rows"
    else:
        samples, how = span / spec.resample + 1, f"samples resampled at {spec.resample:g} s"
    if samples > MAX_SAMPLES:
        raise InputError(
            f"{path}: stages.datagen.import.resample: the {span:g} s record gives {samples:.3g} "
            f"{how} (at most {MAX_SAMPLES:g} samples); lengthen import.resample or cut the "
            "recording"
        )


def _check_plausible(y: np.ndarray, spec: ImportSpec, path: Path, ctx: StageContext) -> None:

    limit = 10.0 * ctx.bench.sensor.range
    if np.max(np.abs(y)) > limit:
        raise InputError(
            f"{path}: column {spec.force!r}: |force| up to {np.max(np.abs(y)):.4g} N, over 10x "
            f"the sensor range; check stages.datagen.import.units.force ({spec.units.force!r})"
        )


def _resample(t, u, y, cmd, ts):

    grid = np.arange(t[0], t[-1] + 1e-12 * ts, ts)
    idx = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, t.size - 1)
    u_new = u[idx]  # the valve command is held between its samples
    y_new = np.interp(grid, t, y)
    c_new = None if cmd is None else np.interp(grid, t, cmd)
    return grid, (u_new, y_new, c_new)


# --------------------------------------------------------------------------- output
_DESCRIPTIONS = {
    "t": ("s", "time of each recorded sample"),
    "u": ("V", "plant input: controller output (valve command), ZOH-equivalent per sample"),
    "y": ("N", "measured force (with sensor noise and ADC quantisation where simulated)"),
    "y_true": ("N", "noise-free simulated force"),
    "command": ("N", "force command (closed-loop excitation), mean over each recording interval"),
    "p_s": ("Pa", "supply pressure at the valve"),
    "x": ("m", "piston position"),
}


def _datasets(rec: dict[str, np.ndarray]) -> dict[str, Dataset]:

    return {k: Dataset(np.asarray(v, float), *_DESCRIPTIONS[k]) for k, v in rec.items()}


def _summary(rec: dict[str, np.ndarray], sample_time: float, how: dict) -> dict:

    y, u = rec["y"], rec["u"]
    out = {
        **how,
        "samples": int(y.size),
        "sample_time": float(sample_time),
        "duration": float(y.size * sample_time),
        "force": {"min": float(y.min()), "max": float(y.max()), "mean": float(y.mean())},
        "u": {"min": float(u.min()), "max": float(u.max()), "rms": float(np.sqrt(np.mean(u**2)))},
    }
    if "y_true" in rec:
        out["noise_rms"] = float(np.sqrt(np.mean((y - rec["y_true"]) ** 2)))
    if "command" in rec:
        out["tracking_rms"] = float(np.sqrt(np.mean((rec["command"] - y) ** 2)))
    return out


STAGE = Stage(
    name="datagen",
    params=Params,
    requires=REQUIRES,
    run=run,
    figures=figures,
    summary=summary_markdown,
    result_keys=RESULT_KEYS,
    report=REPORT,
)
