"""The manifest's bench and controller as the plain parameter sets the physics takes.

:mod:`hydrocli.plant` works on frozen dataclasses (:class:`~hydrocli.plant.params.PlantParams`,
:class:`~hydrocli.plant.params.PIDSettings`) and never sees the manifest's pydantic models;
this module converts.

A manifest may leave the cylinder to the ``sizing`` stage (``bench.cylinder.bore: null`` and
``rod: null``: choose an ISO 3320 pair).  Simulating stages then take the chosen bore and rod
from the sizing artefact, so the plant they simulate is the one that stage sized.

The study's operating point (:func:`operating_point`): the stages in :data:`OPERATING_STAGES`
run at one supply pressure -- the pressure sweep's chosen one (``operating_pressure: sweep``,
the default, when the manifest has that stage), a pinned one (``operating_pressure: 5 MPa``),
or, without a sweep, the bench's relief setting.  The runner hands each of them the bench with
its relief set for that point (:func:`bench_at`), so every ``plant_params(ctx.bench, ...)``
simulates there, and records the point in the stage's results.

The study's controller (:func:`study_controller`): the manifest's PID when it gives gains,
checked on the bench's linearisation before any stage simulates with it; else a PID designed
there to the manifest's margins (:mod:`hydrocli.control.margin_design`).  Either way its output
limit is the valve's effective command limit (:func:`command_limit`).
"""

from __future__ import annotations

import functools
import math
from typing import Any

from hydrocli.control.margin_design import (
    MarginTargets,
    NoDesign,
    check_margins,
    design_pid,
    margin_summary,
)
from hydrocli.control.pid import PID
from hydrocli.errors import InputError, ManifestError
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.outputs import check
from hydrocli.plant.context import OperatingPoint, at_relief, at_supply
from hydrocli.plant.linear import from_physical
from hydrocli.plant.params import PIDSettings, PlantParams, annulus_area
from hydrocli.stages import OPERATING_SOURCE, OPERATING_STAGES
from hydrocli.stages.sizing.params import Requirements

#: Pump mechanical efficiency behind the motor's pressure limit (sizing's default).
MECHANICAL_EFFICIENCY = float(Requirements.model_fields["mechanical_efficiency"].default)

__all__ = [
    "OPERATING_STAGES",
    "OPERATING_SOURCE",
    "bench_at",
    "command_limit",
    "record_controller",
    "pressure_ceiling",
    "rating_check",
    "study_controller",
    "from_bench",
    "operating_point",
    "reference_force",
    "pid_settings",
    "plant_params",
    "sized_bench",
]


def from_bench(bench: Bench) -> PlantParams:
    """Build :class:`PlantParams` from the manifest's bench section.

    Parameters
    ----------
    bench : Bench
        The manifest's bench section, with bore and rod given.

    Raises
    ------
    ManifestError
        If the bore or rod is left to sizing (null).
    """
    cyl, valve = bench.cylinder, bench.valve
    if cyl.bore is None or cyl.rod is None:
        raise ManifestError(
            "manifest",
            "bench.cylinder.bore",
            "not given: the sizing stage proposes an ISO 3320 pair; write it into the manifest",
        )
    A_p = annulus_area(cyl.bore, cyl.rod)
    return PlantParams(
        A_p=A_p,
        x_max=cyl.stroke,
        V_0=A_p * cyl.stroke + cyl.line_volume,
        beta_e=bench.fluid.bulk_modulus,
        m_t=bench.load.mass,
        B_p=bench.load.damping,
        K=bench.load.stiffness,
        C_tp=cyl.cross_leakage,
        Q_n=valve.rated_flow,
        dp_n=valve.rated_pressure_drop,
        K_v=valve.rated_flow / math.sqrt(valve.rated_pressure_drop / 2.0),
        C_l=valve.null_leakage,
        dp_tr=valve.transition_pressure,
        tau_v=valve.time_constant,
        i_n=valve.rated_current,
        i_max=bench.amplifier.max_current,
        K_a=bench.amplifier.gain,
        K_fF=bench.sensor.gain,
        Q_pump=bench.pump.displacement * bench.pump.motor_speed,
        C_pump=bench.pump.leakage,
        p_relief=bench.relief.pressure,
        K_rv=bench.relief.override,
        V_s=bench.lines.supply_volume,
        beta_s=bench.lines.supply_bulk_modulus,
        k_s=bench.lines.supply_loss,
        k_r=bench.lines.return_loss,
    )


def pid_settings(controller: Any) -> PIDSettings:
    """The study's controller as the simulator's :class:`PIDSettings`.

    Parameters
    ----------
    controller : PIDSettings or ControllerConfig
        ``ctx.controller``, or a controller section with its gains and limit given.
    """
    if isinstance(controller, PIDSettings):
        return controller
    return PIDSettings(
        kp=float(controller.kp),
        ki=float(controller.ki),
        kd=float(controller.kd),
        sample_time=float(controller.sample_time),
        output_limit=float(controller.output_limit),
        derivative_filter=float(controller.derivative_filter),
    )


def sized_bench(bench: Bench, inputs: dict[str, Any] | None = None) -> Bench:
    """``bench`` with a cylinder left to sizing filled in from the sizing artefact.

    Parameters
    ----------
    bench : Bench
        The manifest's bench section.
    inputs : dict, optional
        A stage's ``ctx.inputs`` (producer stage -> Artefact).

    Raises
    ------
    InputError
        If the bore or rod is left open and no sizing artefact is read.
    """
    cyl = bench.cylinder
    if cyl.bore is not None and cyl.rod is not None:
        return bench
    sizing = (inputs or {}).get("sizing")
    if sizing is None:
        raise InputError(
            "bench.cylinder.bore/rod: left to sizing (null) but this stage does not read the "
            "sizing artefact; add it to the stage's 'reads' or give bore and rod"
        )
    bore = cyl.bore if cyl.bore is not None else float(sizing["quantities/bore"])
    rod = cyl.rod if cyl.rod is not None else float(sizing["quantities/rod"])
    return bench.model_copy(update={"cylinder": cyl.model_copy(update={"bore": bore, "rod": rod})})


def plant_params(bench: Bench, inputs: dict[str, Any] | None = None) -> PlantParams:
    """:func:`from_bench` of :func:`sized_bench`.

    Parameters
    ----------
    bench : Bench
        The manifest's bench section.
    inputs : dict, optional
        A stage's ``ctx.inputs``.
    """
    return from_bench(sized_bench(bench, inputs))


def reference_force(bench: Bench, inputs: dict[str, Any] | None = None) -> float:
    """The force the bench-relative defaults are fractions of [N].

    The smaller of the force sensor's range and the stall force at the relief setting,
    ``A_p p_relief``: a step to a fraction of it is measurable and within reach.

    Parameters
    ----------
    bench : Bench
        The bench (at the study's operating point, as stages get it in ``ctx.bench``).
    inputs : dict, optional
        A stage's ``ctx.inputs`` (a sized cylinder).
    """
    p = plant_params(bench, inputs)
    return float(min(bench.sensor.range, p.A_p * p.p_relief))


def operating_point(
    setting: str | float,
    bench: Bench,
    inputs: dict[str, Any] | None = None,
    override: float | None = None,
    override_key: str = "",
) -> OperatingPoint:
    """The supply pressure a stage runs at, and where it comes from.

    Parameters
    ----------
    setting : str or float
        The manifest's ``operating_pressure``: ``"sweep"`` or a supply pressure [Pa].
    bench : Bench
        The manifest's bench section (its relief setting is the fallback).
    inputs : dict, optional
        The stage's ``ctx.inputs``; under ``"sweep"`` the pressure sweep's artefact, when
        present, gives the point (its ``operating_pressure`` and ``relief_setting``).
    override : float, optional
        A relief setting the stage's own parameters pin [Pa] (e.g. datagen's
        ``supply_pressure``); it wins over everything.
    override_key : str, optional
        That parameter's manifest key, recorded as the source.
    """
    inputs = inputs or {}
    plant = plant_params(bench, inputs)
    if override is not None:
        return at_relief(plant, override, override_key, "the stage's own relief setting")
    if setting != "sweep":
        return at_supply(plant, float(setting), "operating_pressure", "pinned in the manifest")
    sweep = inputs.get(OPERATING_SOURCE)
    if sweep is None:
        return at_relief(
            plant,
            bench.relief.pressure,
            "bench.relief.pressure",
            "no pressure sweep in the manifest: the bench's relief setting",
        )
    r = sweep.results if hasattr(sweep, "results") else sweep
    return OperatingPoint(
        float(r["operating_pressure"]),
        float(r["relief_setting"]),
        OPERATING_SOURCE,
        str(r.get("operating_pressure_rule", "")),
    )


def bench_at(bench: Bench, op: OperatingPoint) -> Bench:
    """``bench`` with its relief valve set for the operating point ``op``.

    Parameters
    ----------
    bench : Bench
        The manifest's bench section.
    op : hydrocli.plant.context.OperatingPoint
        Where to operate.

    Returns
    -------
    Bench
        ``relief.pressure`` = ``op.relief_setting`` (the rest unchanged).
    """
    relief = bench.relief.model_copy(update={"pressure": op.relief_setting})
    return bench.model_copy(update={"relief": relief})


# --------------------------------------------------------------------------- controller
def command_limit(controller: ControllerConfig, bench: Bench) -> tuple[float, str]:
    """The valve's effective command limit [V] and what sets it.

    ``min(output_limit, min(i_max, i_n) / K_a)``: above ``i_max / K_a`` the amplifier holds
    its current limit, above ``i_n / K_a`` the spool is fully open (the valve's flow
    saturation); a controller output beyond either moves nothing.

    Parameters
    ----------
    controller : ControllerConfig
        The manifest's controller section (``output_limit`` may be null).
    bench : Bench
        The bench (amplifier gain and current limit, valve rated current).

    Returns
    -------
    limit : float
        [V].
    rule : str
        One line: which of the three binds.
    """
    amp, valve = bench.amplifier, bench.valve
    options = {
        "the amplifier's current limit max_current / gain": amp.max_current / amp.gain,
        "the valve's full opening rated_current / gain": valve.rated_current / amp.gain,
    }
    if controller.output_limit is not None:
        options["controller.output_limit"] = float(controller.output_limit)
    rule = min(options, key=lambda k: options[k])
    return float(options[rule]), f"{options[rule]:.4g} V: {rule}"


def study_controller(
    controller: ControllerConfig, bench: Bench, inputs: dict[str, Any] | None = None
) -> tuple[PIDSettings, dict[str, Any]]:
    """The PID every closed-loop stage runs, and how it came about.

    The bench's linearisation (Eq. 12 with the spool lag, at its relief setting -- the
    operating point for the stages that run at one -- and zero load pressure) is the model.
    Without gains in the manifest a PID is designed on it (``controller.design``); with
    gains, their margins on it must reach ``design.accept_phase_margin`` and
    ``accept_gain_margin``.  The output limit is :func:`command_limit`.

    Parameters
    ----------
    controller : ControllerConfig
        The manifest's controller section.
    bench : Bench
        The bench at the stage's operating point.
    inputs : dict, optional
        A stage's ``ctx.inputs`` (a cylinder left to sizing).

    Returns
    -------
    controller : PIDSettings
        Gains, sample time, output limit and derivative filter.
    record : dict
        JSON-able: ``source`` (``manifest`` / ``designed``), ``gains``, ``output_limit`` and
        its ``output_limit_rule``, ``relief_setting`` of the linearisation [Pa], ``margins``,
        ``summary`` (one line), the design's details and ``checks`` (CHECKS_CONVENTION) for the
        stage to add to its own.

    Raises
    ------
    hydrocli.errors.InputError
        A manifest PID below the acceptance margins, or no PID meeting the design margins:
        one line naming the margins.
    """
    return _study_controller(controller, sized_bench(bench, inputs))


@functools.lru_cache(maxsize=16)
def _study_controller(c: ControllerConfig, bench: Bench) -> tuple[PIDSettings, dict]:
    plant = from_bench(bench)
    model = from_physical(plant, valve_lag=True)
    limit, rule = command_limit(c, bench)
    d = c.design
    where = f"the bench's linearisation at {plant.p_relief / 1e6:.4g} MPa relief, p_L = 0"
    record: dict[str, Any] = {"relief_setting": float(plant.p_relief)}
    if c.designed:
        step = reference_force(bench) * bench.sensor.gain
        targets = MarginTargets(d.phase_margin, d.gain_margin, d.noise_gain_max, limit, step)
        try:
            pid, info = design_pid(model, c.sample_time, targets, c.derivative_filter)
        except NoDesign as exc:
            raise InputError(
                f"controller: no PID designed from the bench: on {where}, {exc}; give "
                "controller.kp/ki/kd or relax controller.design"
            ) from None
        record |= {"source": "designed", **info}
        margins = info["margins"]
    else:
        given = (c.kp or 0.0, c.ki or 0.0, c.kd or 0.0)  # all three given (validated)
        pid = PID(*given, c.sample_time, limit, c.derivative_filter)
        passed, margins = check_margins(model, pid, d.accept_phase_margin, d.accept_gain_margin)
        if not passed:
            raise InputError(
                f"controller: the manifest's PID (kp {c.kp:g}, ki {c.ki:g}, kd {c.kd:g}) on "
                f"{where}: {margin_summary(margins)}; a manifest PID needs phase margin >= "
                f"{d.accept_phase_margin:g} deg and gain margin >= {d.accept_gain_margin:g} "
                "dB: retune it, or remove kp/ki/kd to design one from the bench"
            )
        record |= {"source": "manifest", "margins": margins}
    kp, ki, kd = (float(g) for g in pid.gains)
    out = PIDSettings(kp, ki, kd, float(c.sample_time), limit, float(c.derivative_filter))
    record |= {
        "gains": list(pid.gains),
        "output_limit": limit,
        "output_limit_rule": rule,
        "summary": f"{'designed from the bench' if c.designed else 'the manifest PID'} "
        f"(kp {pid.gains[0]:.4g}, ki {pid.gains[1]:.4g}, kd {pid.gains[2]:.4g}, output "
        f"limit {limit:.4g} V) on {where}: {margin_summary(margins)}",
        "checks": [_limit_check(c, limit, rule)],
    }
    return out, record


def _limit_check(c: ControllerConfig, limit: float, rule: str) -> dict:
    """The manifest's output limit is one the valve can act on."""
    asked = float(c.output_limit) if c.output_limit is not None else limit
    return check(
        "controller_output_within_valve_limit",
        asked,
        limit,
        "V",
        "<=",
        f"controller output limit {asked:.4g} V; the valve's effective command limit is {rule}"
        + ("" if asked <= limit * (1 + 1e-9) else "; the study clamps the controller there"),
    )


def record_controller(output: Any, ctx: Any) -> Any:
    """``output`` (a StageOutput) with the study's controller in its results.

    ``results["controller"]`` is ``ctx.controller_record`` without its checks; those join
    the stage's own ``checks`` (and ``checks_failed``).

    Parameters
    ----------
    output : hydrocli.stages.base.StageOutput
    ctx : hydrocli.stages.base.StageContext

    Returns
    -------
    hydrocli.stages.base.StageOutput
        The same object.
    """
    record = dict(ctx.controller_record)
    if not record:
        return output
    extra = record.pop("checks", [])
    r = output.results
    r["controller"] = record
    r["checks"] = [*r.get("checks", []), *extra]
    r["checks_failed"] = [c["name"] for c in r["checks"] if not c["passed"]]
    return output


# --------------------------------------------------------------------------- ratings
def pressure_ceiling(bench: Bench) -> tuple[float, str]:
    """The highest relief setting the study uses unless the manifest asks for more [Pa].

    The least of the relief setting (what the bench is set up for), the cylinder's rated
    pressure (its data sheet; null: the relief setting) and the pressure at which the pump's
    full flow takes the motor's rated power, ``P_motor eta_m / Q_th`` (eta_m as sizing's
    default).

    Parameters
    ----------
    bench : Bench
        The manifest's bench (its own relief setting, not an operating point's).

    Returns
    -------
    pressure : float
        [Pa].
    rule : str
        One line: which rating binds.
    """
    q_th = bench.pump.displacement * bench.pump.motor_speed
    options = {
        "the relief setting bench.relief.pressure": float(bench.relief.pressure),
        f"what the {bench.pump.motor_power / 1e3:.4g} kW motor drives at the pump's "
        f"{q_th * 6e4:.4g} L/min (eta_m {MECHANICAL_EFFICIENCY:g})": float(
            bench.pump.motor_power * MECHANICAL_EFFICIENCY / q_th
        ),
    }
    if bench.cylinder.rated_pressure is not None:
        options["the cylinder's rated_pressure"] = float(bench.cylinder.rated_pressure)
    rule = min(options, key=lambda k: options[k])
    return options[rule], f"{options[rule] / 1e6:.4g} MPa, {rule}"


def rating_check(bench: Bench, pressure: float, what: str) -> dict[str, Any]:
    """A check that ``pressure`` stays within the bench's ratings (:func:`pressure_ceiling`).

    Parameters
    ----------
    bench : Bench
        The manifest's bench.
    pressure : float
        The highest relief setting the stage runs at [Pa].
    what : str
        What that pressure is, for the message (e.g. ``"the operating pressure"``).

    Returns
    -------
    dict
        ``within_bench_ratings`` (CHECKS_CONVENTION): fails above the ceiling -- the manifest
        asked for it explicitly, and the warning says what it exceeds.
    """
    ceiling, rule = pressure_ceiling(bench)
    return check(
        "within_bench_ratings",
        pressure,
        ceiling * (1 + 1e-9),
        "Pa",
        "<=",
        f"{what} {pressure / 1e6:.4g} MPa "
        + ("is within" if pressure <= ceiling * (1 + 1e-9) else "is above, as the manifest asks,")
        + f" the bench's ceiling {rule}",
    )
