"""The ``sizing`` stage's computation and its :class:`~hydrocli.stages.base.Stage`; what it does
and what it writes: :mod:`hydrocli.stages.sizing`."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hydrocli.errors import InputError
from hydrocli.manifest import Bench
from hydrocli.outputs import check, checks_failed
from hydrocli.plant.params import annulus_area
from hydrocli.stages.base import Dataset, Stage, StageContext, StageOutput
from hydrocli.stages.sizing.figures import figures
from hydrocli.stages.sizing.params import REQUIRES, Params, Requirements
from hydrocli.stages.sizing.report import REPORT
from hydrocli.stages.sizing.results import RESULT_KEYS
from hydrocli.stages.sizing.summary import summary_markdown

__all__ = [
    "STAGE",
    "REQUIRES",
    "Requirements",
    "Params",
    "choose_cylinder",
    "motor_power_needed",
    "valve_flow_at_drop",
    "resolve",
    "requirement_sources",
    "DERIVED_FROM",
    "size",
    "run",
    "summary_markdown",
    "figures",
]

#: ISO 3320 cylinder bores and piston-rod diameters [mm].
ISO3320_BORES = (8, 10, 12, 16, 20, 25, 32, 40, 50, 63, 80, 100, 125, 160, 200, 250, 320, 400, 500)
ISO3320_RODS = (
    4,
    5,
    6,
    8,
    10,
    12,
    14,
    16,
    18,
    20,
    22,
    25,
    28,
    32,
    36,
    40,
    45,
    50,
    56,
    63,
    70,
    80,
    90,
    100,
    110,
    125,
    140,
    160,
    180,
    200,
    220,
    250,
    280,
    320,
    360,
)


def choose_cylinder(
    max_load: float, p_s: float, ratio: float, rod_ratio: float
) -> tuple[float, float]:
    """Smallest ISO 3320 bore and the standard rod nearest ``rod_ratio`` x bore [m] that keep
    ``p_L <= ratio * p_s`` at ``max_load`` [N] (``ValueError``: no bore is large enough).
    """
    for bore_mm in ISO3320_BORES:
        rod_mm = min(ISO3320_RODS, key=lambda r: abs(r - rod_ratio * bore_mm))
        if rod_mm >= bore_mm:
            continue
        area = annulus_area(bore_mm * 1e-3, rod_mm * 1e-3)
        if max_load / area <= ratio * p_s:
            return bore_mm * 1e-3, rod_mm * 1e-3
    raise ValueError(f"no ISO 3320 bore up to 500 mm carries {max_load:.0f} N at {p_s:.3g} Pa")


def motor_power_needed(pressure: float, q_theoretical: float, eta_m: float) -> float:
    """Electric motor power the pump needs, ``P = p Q_th / eta_m`` [W].

    The pump delivers ``Q = eta_v Q_th`` at ``p``; its shaft takes ``p Q / (eta_v eta_m)``
    (total efficiency ``eta_v eta_m``), which is ``p Q_th / eta_m``: the volumetric
    efficiency counts once, and cancels.
    """
    return pressure * q_theoretical / eta_m


def valve_flow_at_drop(rated_flow: float, rated_drop: float, drop: float) -> float:
    """Flow through a fully open servo valve at the pressure drop ``drop`` [m^3/s].

    The rated-drop convention of servo-valve data sheets: ``q = q_N sqrt(dp / dp_N)``, ``dp``
    the drop over the valve (both metering edges), ``q_N`` the flow at ``dp_N``; no drop
    (<= 0) passes no flow.
    """
    return rated_flow * math.sqrt(max(drop, 0.0) / rated_drop)


def resolve(req: Requirements, bench: Bench) -> Requirements:
    """The requirements with every unset one taken from the bench: ``max_load`` = sensor range,
    ``rated_pressure`` = relief setting, ``stroke`` = the cylinder's (``max_piston_speed`` needs
    the area: see :func:`size`).
    """
    derived = {
        "max_load": bench.sensor.range,
        "rated_pressure": bench.relief.pressure,
        "stroke": bench.cylinder.stroke,
    }
    unset = {k: v for k, v in derived.items() if getattr(req, k) is None}
    return req.model_copy(update=unset) if unset else req


#: Where each requirement comes from when the manifest leaves it out.
DERIVED_FROM = {
    "max_load": "bench.sensor.range",
    "rated_pressure": "bench.relief.pressure",
    "stroke": "bench.cylinder.stroke",
    "max_piston_speed": "the pump's delivered flow / A_p",
}

#: Servo-valve makers' rule: the valve's 90 deg phase frequency at least this many times the
#: bandwidth the force loop must reach, so the valve adds little phase where the loop crosses
#: over.  (Not the load's hydraulic resonance, the position-servo rule: on a stiff force bench
#: that resonance lies far above any servo valve, and the rule failed on every shipped bench.)
VALVE_BANDWIDTH_FACTOR = 3.0
#: A first-order spool lag ``tau_v`` read as the second-order valve of damping 0.7 with the same
#: low-frequency lag (``2 zeta / omega_n = tau_v``): its 90 deg phase frequency is 1.4 / tau_v.
VALVE_90_DEG = 1.4


def _cylinder(req: Requirements, bench: Bench) -> tuple[float, float, bool]:
    """Bore and rod (given, or the smallest ISO pair that meets the 2/3 rule) and whether
    they were chosen."""
    cyl = bench.cylinder
    if cyl.bore is not None and cyl.rod is not None:
        return cyl.bore, cyl.rod, False
    assert req.max_load is not None and req.rated_pressure is not None
    try:
        bore, rod = choose_cylinder(
            req.max_load, req.rated_pressure, req.load_pressure_ratio, req.rod_ratio
        )
    except ValueError:
        raise InputError(
            f"sizing: requirements.max_load {req.max_load / 1e3:g} kN at rated_pressure "
            f"{req.rated_pressure / 1e6:.4g} MPa: no ISO 3320 bore up to 500 mm keeps p_L <= "
            f"{req.load_pressure_ratio:.3g} p_s (raise the pressure or lower the load)"
        ) from None
    return bore, rod, True


def requirement_sources(req: Requirements) -> dict[str, str]:
    """Where each requirement comes from: ``manifest`` or the bench key it is derived from."""
    return {k: "manifest" if getattr(req, k) is not None else d for k, d in DERIVED_FROM.items()}


def size(req: Requirements, bench: Bench) -> dict[str, Any]:
    """The sizing quantities (name -> value, SI unit, description), the design checks, the
    requirements used and where each came from, and whether the cylinder was chosen (pure).

    An :class:`~hydrocli.errors.InputError` when the cylinder must be chosen and no ISO 3320
    bore is large enough.
    """
    sources = requirement_sources(req)
    req = resolve(req, bench)
    bore, rod, chosen = _cylinder(req, bench)
    assert req.max_load is not None and req.rated_pressure is not None
    A_p = annulus_area(bore, rod)
    dp_valve = req.rated_pressure - req.max_load / A_p  # the valve's drop at the max load
    v = bench.valve
    q_valve = valve_flow_at_drop(v.rated_flow, v.rated_pressure_drop, dp_valve)
    if req.max_piston_speed is None:  # what the power unit was chosen to move, not the valve
        q_pump = bench.pump.displacement * bench.pump.motor_speed * req.volumetric_efficiency
        req = req.model_copy(update={"max_piston_speed": q_pump / A_p})
    q = _quantities(req, bench, bore, rod, chosen, dp_valve, q_valve)
    checks = _checks(req, bench, q, sourced_speed=sources["max_piston_speed"] == "manifest")
    units = {"max_load": "N", "rated_pressure": "Pa", "stroke": "m", "max_piston_speed": "m/s"}
    requirements = {
        k: {"value": float(getattr(req, k)), "unit": u, "from": sources[k]}
        for k, u in units.items()
    }
    if req.force_bandwidth is not None:  # asked for, never derived
        requirements["force_bandwidth"] = {
            "value": req.force_bandwidth,
            "unit": "Hz",
            "from": "manifest",
        }
    return {
        "quantities": q,
        "checks": checks,
        "requirements": requirements,
        "cylinder_chosen": chosen,
    }


Quantities = dict[str, tuple[float, str, str]]


def _quantities(
    req: Requirements,
    bench: Bench,
    bore: float,
    rod: float,
    chosen: bool,
    dp_valve: float,
    q_valve: float,
) -> Quantities:
    """Every sized quantity: name -> (SI value, unit, how it is computed)."""
    assert req.max_load is not None and req.rated_pressure is not None
    assert req.stroke is not None and req.max_piston_speed is not None
    cyl = bench.cylinder
    A_p = annulus_area(bore, rod)
    p_L = req.max_load / A_p
    p_s = req.rated_pressure
    p_work = p_L / req.load_pressure_ratio  # supply pressure the 2/3 rule asks for
    q_demand = A_p * req.max_piston_speed
    n = bench.pump.motor_speed / (2 * math.pi)  # rev/s
    disp_rev = bench.pump.displacement * 2 * math.pi  # m^3/rev
    q_pump_th = disp_rev * n
    q_pump = q_pump_th * req.volumetric_efficiency
    power = motor_power_needed(max(p_s, p_work), q_pump_th, req.mechanical_efficiency)
    d_pressure = math.sqrt(4 * q_pump / (math.pi * req.pressure_line_velocity))
    V_t = 2 * (A_p * req.stroke + cyl.line_volume)
    K_h = 4 * bench.fluid.bulk_modulus * A_p**2 / V_t
    m_t = bench.load.mass
    u_in = req.amplifier_input_range or bench.amplifier.supply_voltage
    tag = " (chosen, ISO 3320)" if chosen else ""
    q: Quantities = {
        "bore": (bore, "m", "piston diameter D" + tag),
        "rod": (rod, "m", "rod diameter d" + tag),
        "annulus_area": (A_p, "m^2", "A_p = pi/4 (D^2 - d^2)"),
        "max_load_pressure": (p_L, "Pa", "p_L at max load = F_max / A_p"),
        "required_supply_pressure": (p_work, "Pa", "p_L / (2/3): supply the design rule asks"),
        "flow_demand": (q_demand, "m^3/s", "A_p * v_max"),
        "pump_flow_theoretical": (q_pump_th, "m^3/s", "displacement * motor speed"),
        "pump_flow": (q_pump, "m^3/s", "theoretical * eta_v"),
        "pump_displacement_needed": (
            q_demand / (n * req.volumetric_efficiency),
            "m^3/rev",
            "flow demand / (n eta_v)",
        ),
        "motor_power_needed": (power, "W", "max(p_s, p_L / (2/3)) * Q_th / eta_m"),
        "valve_pressure_drop": (dp_valve, "Pa", "p_s - p_L at the max load"),
        "valve_flow_at_drop": (q_valve, "m^3/s", "q_N sqrt((p_s - p_L) / dp_N)"),
        "pressure_line_diameter": (d_pressure, "m", "sqrt(4 Q / (pi v)), pressure line"),
        "return_line_diameter": (
            math.sqrt(4 * q_pump / (math.pi * req.return_line_velocity)),
            "m",
            "return line",
        ),
        "suction_line_diameter": (
            math.sqrt(4 * q_pump_th / (math.pi * req.suction_line_velocity)),
            "m",
            "suction line",
        ),
        "hydraulic_stiffness": (K_h, "N/m", "K_h = 4 beta_e A_p^2 / V_t"),
        "omega_h": (math.sqrt(K_h / m_t), "rad/s", "sqrt(4 beta_e A_p^2 / (V_t m_t))"),
        "omega_h_with_load_spring": (
            math.sqrt((K_h + bench.load.stiffness) / m_t),
            "rad/s",
            "sqrt((K_h + K) / m_t)",
        ),
        **_valve_bandwidth(bench),
        "sensor_gain": (req.sensor_output_range / bench.sensor.range, "V/N", "U_max / F_range"),
        "amplifier_gain": (bench.amplifier.max_current / u_in, "A/V", "i_max / U_in"),
    }
    q.update(_pipe(req, bench, p_work, q_pump, d_pressure))
    return q


def _valve_bandwidth(bench: Bench) -> Quantities:
    """The force-loop bandwidth the valve allows [Hz] (none for a valve modelled as a gain)."""
    tau = bench.valve.time_constant
    if tau <= 0:
        return {}
    allowed = VALVE_90_DEG / tau / VALVE_BANDWIDTH_FACTOR / (2 * math.pi)
    return {"force_bandwidth_valve_allows": (allowed, "Hz", "1.4 / tau_v / 3, in Hz")}


def _pipe(
    req: Requirements, bench: Bench, p_work: float, q_pump: float, d_pressure: float
) -> Quantities:
    """Barlow wall of the pressure line (the chosen pipe's, or for the computed diameter)."""
    assert req.rated_pressure is not None
    sigma = req.pipe_tensile_strength / req.pipe_safety_factor
    p_pipe = max(req.rated_pressure, p_work, bench.relief.pressure)
    if req.pipe_inner_diameter is None:
        wall = p_pipe * d_pressure / (2 * sigma)
        return {"pipe_wall_needed": (wall, "m", "Barlow wall for the computed line diameter")}
    d_i = req.pipe_inner_diameter
    return {
        "pipe_wall_needed": (p_pipe * d_i / (2 * sigma), "m", "Barlow: t = p d / (2 sigma/S)"),
        "pipe_velocity": (4 * q_pump / (math.pi * d_i**2), "m/s", "mean velocity, chosen pipe"),
    }


def _mpa(x: float) -> str:
    return f"{x / 1e6:.3g} MPa"


def _lpm(x: float) -> str:
    return f"{x * 6e4:.4g} L/min"


def _kn(x: float) -> str:
    return f"{x / 1e3:.4g} kN"


def _verb(ok: bool, yes: str, no: str) -> str:
    return yes if ok else no


def _checks(
    req: Requirements, bench: Bench, q: Quantities, sourced_speed: bool
) -> list[dict[str, Any]]:
    """The design checks, each with a message naming the requirement and the numbers.

    ``sourced_speed``: the piston speed is the manifest's requirement; derived from the pump,
    the pump is not checked against itself.
    """
    assert req.max_load is not None and req.rated_pressure is not None
    assert req.stroke is not None
    val = {k: v for k, (v, _, _) in q.items()}
    F, p_s, ratio = req.max_load, req.rated_pressure, req.load_pressure_ratio
    p_L, demand, pump = val["max_load_pressure"], val["flow_demand"], val["pump_flow"]
    f_reach = val["annulus_area"] * p_s
    out = [
        check(
            "load_pressure_within_2/3_supply",
            p_L,
            ratio * p_s,
            "Pa",
            "<=",
            f"p_L at the max load {_kn(F)} is {_mpa(p_L)}, "
            + _verb(p_L <= ratio * p_s, "within", "above")
            + f" {ratio:.3g} x rated {_mpa(p_s)} = {_mpa(ratio * p_s)}",
        ),
        check(
            "force_reachable_at_rated_pressure",
            f_reach,
            F,
            "N",
            ">=",
            f"A_p p_s = {_kn(f_reach)} at rated {_mpa(p_s)} "
            + _verb(f_reach >= F, "reaches", "falls short of")
            + f" the max load {_kn(F)}",
        ),
        check(
            "sensor_range_covers_max_load",
            bench.sensor.range,
            F,
            "N",
            ">=",
            f"sensor range {_kn(bench.sensor.range)} "
            + _verb(bench.sensor.range >= F, "covers", "is below")
            + f" the max load {_kn(F)}",
        ),
        check(
            "cylinder_stroke_covers_requirement",
            bench.cylinder.stroke,
            req.stroke,
            "m",
            ">=",
            f"cylinder stroke {bench.cylinder.stroke * 1e3:.4g} mm against the required "
            f"{req.stroke * 1e3:.4g} mm",
        ),
        check(
            "motor_power_sufficient",
            val["motor_power_needed"],
            bench.pump.motor_power,
            "W",
            "<=",
            f"the pump needs {val['motor_power_needed'] / 1e3:.4g} kW (p Q_th / eta_m); the "
            f"motor gives {bench.pump.motor_power / 1e3:.4g} kW",
        ),
    ]
    if sourced_speed:  # a speed derived from the pump is not checked against the pump
        out.insert(4, _pump_check(req, pump, demand))
    out += _valve_checks(req, bench, val, sourced_speed)
    out += _relief_checks(bench, val)
    out += _pipe_checks(req, val)
    return out


def _pump_check(req: Requirements, pump: float, demand: float) -> dict[str, Any]:
    return check(
        "pump_flow_covers_demand",
        pump,
        demand,
        "m^3/s",
        ">=",
        f"pump delivers {_lpm(pump)} against {_lpm(demand)} demanded "
        f"(A_p x {req.max_piston_speed:.3g} m/s)",
    )


def _valve_checks(
    req: Requirements, bench: Bench, val: dict[str, float], sourced_speed: bool
) -> list[dict[str, Any]]:
    """The valve's drop at the max load, its flow, and its bandwidth against the one asked.

    A stated piston speed is checked at the max load (the drop ``p_s - p_L`` left there); the
    default, the pump's flow, at no load (the whole supply across the valve): can the valve pass
    what the power unit delivers at all.
    """
    dp, demand = val["valve_pressure_drop"], val["flow_demand"]
    if sourced_speed:
        q_v, where = val["valve_flow_at_drop"], f"its drop p_s - p_L = {_mpa(dp)} at the max load"
    else:
        assert req.rated_pressure is not None
        v = bench.valve
        q_v = valve_flow_at_drop(v.rated_flow, v.rated_pressure_drop, req.rated_pressure)
        where = (
            f"no load (the whole {_mpa(req.rated_pressure)} across it; no speed requirement "
            "given: the pump's flow)"
        )
    return [
        check(
            "valve_drop_positive_at_max_load",
            dp,
            0.0,
            "Pa",
            ">=",
            f"the valve is left p_s - p_L = {_mpa(dp)} at the max load"
            + ("" if dp > 0 else ": no drop, no flow -- the load needs more than the supply"),
        ),
        check(
            "valve_flow_covers_demand",
            q_v,
            demand,
            "m^3/s",
            ">=",
            f"the valve passes {_lpm(q_v)} at {where} against {_lpm(demand)} demanded "
            f"(A_p x {req.max_piston_speed:.3g} m/s)",
        ),
    ] + _bandwidth_checks(req, bench)


def _bandwidth_checks(req: Requirements, bench: Bench) -> list[dict[str, Any]]:
    """The valve's 90 deg phase frequency against 3 x the force bandwidth asked, if asked."""
    if req.force_bandwidth is None:
        return []
    tau = bench.valve.time_constant
    w90 = VALVE_90_DEG / tau if tau > 0 else math.inf
    need = VALVE_BANDWIDTH_FACTOR * 2 * math.pi * req.force_bandwidth
    valve = (
        f"the valve's 90 deg phase frequency {w90:.4g} rad/s ({VALVE_90_DEG:g} / tau_v, "
        f"tau_v {tau * 1e3:.3g} ms)"
        if tau > 0
        else "the valve is modelled as a pure gain (tau_v 0)"
    )
    return [
        check(
            "valve_bandwidth_covers_force_bandwidth",
            w90,
            need,
            "rad/s",
            ">=",
            f"{valve} against {VALVE_BANDWIDTH_FACTOR:g} x the force bandwidth asked, "
            f"{req.force_bandwidth:.3g} Hz ({need:.4g} rad/s; valve makers' rule)",
        )
    ]


def _relief_checks(bench: Bench, val: dict[str, float]) -> list[dict[str, Any]]:
    rel, q_th, p_work = bench.relief, val["pump_flow_theoretical"], val["required_supply_pressure"]
    return [
        check(
            "relief_rated_flow_covers_pump",
            rel.rated_flow,
            q_th,
            "m^3/s",
            ">=",
            f"relief valve rated {_lpm(rel.rated_flow)} against the pump's {_lpm(q_th)}",
        ),
        check(
            "relief_range_covers_working_pressure",
            rel.max_pressure,
            p_work,
            "Pa",
            ">=",
            f"relief settable to {_mpa(rel.max_pressure)}; the 2/3 rule asks {_mpa(p_work)}",
        ),
    ]


def _pipe_checks(req: Requirements, val: dict[str, float]) -> list[dict[str, Any]]:
    if req.pipe_inner_diameter is None or req.pipe_wall is None:
        return []
    v, wall = val["pipe_velocity"], val["pipe_wall_needed"]
    return [
        check(
            "pipe_diameter_keeps_velocity",
            v,
            req.pressure_line_velocity,
            "m/s",
            "<=",
            f"mean velocity {v:.3g} m/s in the {req.pipe_inner_diameter * 1e3:.3g} mm pipe "
            f"against {req.pressure_line_velocity:.3g} m/s allowed",
        ),
        check(
            "pipe_wall_holds_pressure",
            req.pipe_wall,
            wall,
            "m",
            ">=",
            f"pipe wall {req.pipe_wall * 1e3:.3g} mm against {wall * 1e3:.3g} mm (Barlow)",
        ),
    ]


def run(params: Params, ctx: StageContext) -> StageOutput:
    """Size the bench (areas, pressures, flows, pump, motor, pipes) and check each limit."""
    sized = size(params.requirements, ctx.bench)
    datasets = {
        f"quantities/{k}": Dataset(np.float64(v), u, d)
        for k, (v, u, d) in sized["quantities"].items()
    }
    checks = sized["checks"]
    datasets["checks/name"] = Dataset([c["name"] for c in checks], "", "design check")
    datasets["checks/passed"] = Dataset(np.array([c["passed"] for c in checks]), "", "1 = pass")
    datasets["checks/value"] = Dataset(_column(checks, "value"), "", "value")
    datasets["checks/limit"] = Dataset(_column(checks, "limit"), "", "limit")
    datasets["checks/margin"] = Dataset(
        _column(checks, "margin"),
        "",
        "limit - value (<=) or value - limit (>=); < 0 fails",
    )
    datasets["checks/unit"] = Dataset([c["unit"] for c in checks], "", "unit of value/limit")
    results = {
        **{k: v for k, (v, _, _) in sized["quantities"].items()},
        "cylinder_chosen": sized["cylinder_chosen"],
        "requirements": sized["requirements"],
        "checks": checks,
        "checks_failed": checks_failed(checks),
    }
    return StageOutput(datasets, results)


def _column(checks: list[dict[str, Any]], key: str) -> np.ndarray:
    """One field of the checks as floats (a non-finite value, stored as None, is NaN)."""

    return np.array([np.nan if c[key] is None else c[key] for c in checks], dtype=float)


STAGE = Stage(
    name="sizing",
    params=Params,
    requires=REQUIRES,
    run=run,
    figures=figures,
    summary=summary_markdown,
    result_keys=RESULT_KEYS,
    report=REPORT,
    closes_loop=False,
)
