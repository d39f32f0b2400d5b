"""Stage ``sizing``: size and check the bench's components from its requirements.

Every computed quantity is a dataset with units; every check is recorded as pass/fail with its
margin.  Requirements the manifest does not give come from the bench section (the sensor range
is the largest load, the relief setting the rated pressure, the cylinder's stroke the stroke).
A failed check is reported, not hidden; ``--strict`` makes it an error.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from pydantic import Field, model_validator

from hydrocli.manifest import Bench, StageConfig, Strict
from hydrocli.plant.params import annulus_area
from hydrocli.stages.base import Dataset, StageContext, StageOutput
from hydrocli.units import Force, Length, Pressure, Quantity, Speed, Voltage

__all__ = [
    "REQUIRES",
    "Requirements",
    "Params",
    "choose_cylinder",
    "resolve",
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

Ratio = Quantity("")


class Requirements(Strict):
    """What the bench must achieve, and the design rules the sizing applies (SI units)."""

    max_load: Force | None = Field(
        None, description="largest force the bench must apply (default: bench.sensor.range)"
    )
    rated_pressure: Pressure | None = Field(
        None, description="rated system pressure p_s (default: bench.relief.pressure)"
    )
    stroke: Length | None = Field(
        None, description="stroke each side of centre (default: bench.cylinder.stroke)"
    )
    max_piston_speed: Speed = Field(0.08, description="largest piston speed under load")
    load_pressure_ratio: float = Field(2 / 3, gt=0, lt=1, description="design limit p_L / p_s")
    volumetric_efficiency: float = Field(0.92, gt=0, le=1, description="pump eta_v")
    mechanical_efficiency: float = Field(0.90, gt=0, le=1, description="pump eta_m")
    pressure_line_velocity: Speed = Field(4.0, description="allowed mean velocity, pressure line")
    return_line_velocity: Speed = Field(2.0, description="allowed mean velocity, return line")
    suction_line_velocity: Speed = Field(1.0, description="allowed mean velocity, suction line")
    pipe_tensile_strength: Pressure = Field(410e6, description="pipe material strength (steel 20)")
    pipe_safety_factor: float = Field(6.0, gt=1, description="on tensile strength (Barlow)")
    pipe_inner_diameter: Length | None = Field(
        None, description="inner diameter of the pipe chosen, or null (computed)"
    )
    pipe_wall: Length | None = Field(None, description="wall of the chosen pipe, or null")
    sensor_output_range: Voltage = Field(10.0, description="sensor output span at full range")
    amplifier_input_range: Voltage | None = Field(
        None,
        description="amplifier input span for max current (default: its supply voltage)",
    )
    rod_ratio: float = Field(0.56, gt=0, lt=1, description="d/D used when choosing an ISO pair")


class Params(StageConfig):
    """Manifest keys of the ``sizing`` stage."""

    requirements: Requirements = Field(
        Requirements(), description="what the bench must achieve and the design rules"
    )

    @model_validator(mode="after")
    def _pipe_pair(self) -> Params:
        r = self.requirements
        if (r.pipe_inner_diameter is None) != (r.pipe_wall is None):
            raise ValueError("give both pipe_inner_diameter and pipe_wall, or neither")
        return self


REQUIRES: tuple[str, ...] = ()


def choose_cylinder(
    max_load: float, p_s: float, ratio: float, rod_ratio: float
) -> tuple[float, float]:
    """Smallest ISO 3320 bore (with the nearest standard rod) that keeps p_L <= ratio * p_s.

    Parameters
    ----------
    max_load : float
        Largest force the cylinder must apply [N].
    p_s : float
        Rated supply (relief) pressure [Pa].
    ratio : float
        Design limit of the load pressure, ``p_L / p_s`` (e.g. 2/3).
    rod_ratio : float
        Rod-to-bore diameter ratio ``d/D`` the rod is chosen nearest to.

    Returns
    -------
    bore, rod : float
        Bore and rod diameters [m].

    Raises
    ------
    ValueError
        If no ISO 3320 bore is large enough.
    """
    for bore_mm in ISO3320_BORES:
        rod_mm = min(ISO3320_RODS, key=lambda r: abs(r - rod_ratio * bore_mm))
        if rod_mm >= bore_mm:
            continue
        area = annulus_area(bore_mm * 1e-3, rod_mm * 1e-3)
        if max_load / area <= ratio * p_s:
            return bore_mm * 1e-3, rod_mm * 1e-3
    raise ValueError(f"no ISO 3320 bore up to 500 mm carries {max_load:.0f} N at {p_s:.3g} Pa")


def _check(name: str, value: float, limit: float, unit: str, kind: str) -> dict[str, Any]:
    """``kind`` '<=' passes when value <= limit; '>=' when value >= limit."""
    margin = limit - value if kind == "<=" else value - limit
    return {
        "name": name,
        "value": value,
        "limit": limit,
        "unit": unit,
        "kind": kind,
        "margin": margin,
        "passed": bool(margin >= 0),
    }


def resolve(req: Requirements, bench: Bench) -> Requirements:
    """The requirements with every unset one taken from the bench section.

    Parameters
    ----------
    req : Requirements
        As in the manifest.
    bench : Bench
        The manifest's bench.

    Returns
    -------
    Requirements
        ``max_load`` = sensor range, ``rated_pressure`` = relief setting, ``stroke`` = the
        cylinder's stroke, where not given.
    """
    derived = {
        "max_load": bench.sensor.range,
        "rated_pressure": bench.relief.pressure,
        "stroke": bench.cylinder.stroke,
    }
    unset = {k: v for k, v in derived.items() if getattr(req, k) is None}
    return req.model_copy(update=unset) if unset else req


def size(req: Requirements, bench: Bench) -> dict[str, Any]:
    """Compute the sizing quantities and checks (pure; SI in, SI out).

    Parameters
    ----------
    req : Requirements
        What the bench must achieve (unset ones come from ``bench``, see :func:`resolve`).
    bench : hydrocli.manifest.Bench
        The bench hardware; a cylinder without bore or rod is chosen here.

    Returns
    -------
    dict
        ``quantities``: name -> (value, SI unit, description); ``checks``: one dict per design
        check (``name``, ``value``, ``limit``, ``unit``, ``kind``, ``margin``, ``passed``);
        ``cylinder_chosen``: whether the cylinder was chosen rather than given.

    Raises
    ------
    ValueError
        If the cylinder must be chosen and no ISO 3320 bore is large enough.
    """
    req = resolve(req, bench)
    assert req.max_load is not None and req.rated_pressure is not None and req.stroke is not None
    cyl = bench.cylinder
    chosen = cyl.bore is None or cyl.rod is None
    if cyl.bore is not None and cyl.rod is not None:
        bore, rod = cyl.bore, cyl.rod
    else:
        bore, rod = choose_cylinder(
            req.max_load, req.rated_pressure, req.load_pressure_ratio, req.rod_ratio
        )
    A_p = annulus_area(bore, rod)
    p_L = req.max_load / A_p
    p_s = req.rated_pressure
    p_work = p_L / req.load_pressure_ratio  # supply pressure the 2/3 rule asks for
    q_demand = A_p * req.max_piston_speed
    n = bench.pump.motor_speed / (2 * math.pi)  # rev/s
    disp_rev = bench.pump.displacement * 2 * math.pi  # m^3/rev
    q_pump_th = disp_rev * n
    q_pump = q_pump_th * req.volumetric_efficiency
    disp_needed = q_demand / (n * req.volumetric_efficiency)
    power = max(p_s, p_work) * q_pump_th / (req.volumetric_efficiency * req.mechanical_efficiency)
    dp_valve = p_s * (1 - req.load_pressure_ratio)  # drop left at the design load point
    q_valve = bench.valve.rated_flow * math.sqrt(dp_valve / bench.valve.rated_pressure_drop)
    d_pressure = math.sqrt(4 * q_pump / (math.pi * req.pressure_line_velocity))
    d_return = math.sqrt(4 * q_pump / (math.pi * req.return_line_velocity))
    d_suction = math.sqrt(4 * q_pump_th / (math.pi * req.suction_line_velocity))
    sigma = req.pipe_tensile_strength / req.pipe_safety_factor
    p_pipe = max(p_s, p_work, bench.relief.pressure)
    V_t = 2 * (A_p * req.stroke + cyl.line_volume)
    K_h = 4 * bench.fluid.bulk_modulus * A_p**2 / V_t
    m_t = bench.load.mass
    u_in = req.amplifier_input_range or bench.amplifier.supply_voltage
    q = {
        "bore": (bore, "m", "piston diameter D" + (" (chosen, ISO 3320)" if chosen else "")),
        "rod": (rod, "m", "rod diameter d" + (" (chosen, ISO 3320)" if chosen else "")),
        "annulus_area": (A_p, "m^2", "A_p = pi/4 (D^2 - d^2)"),
        "max_load_pressure": (p_L, "Pa", "p_L at max load = F_max / A_p"),
        "required_supply_pressure": (p_work, "Pa", "p_L / (2/3): supply the design rule asks"),
        "flow_demand": (q_demand, "m^3/s", "A_p * v_max"),
        "pump_flow_theoretical": (q_pump_th, "m^3/s", "displacement * motor speed"),
        "pump_flow": (q_pump, "m^3/s", "theoretical * eta_v"),
        "pump_displacement_needed": (disp_needed, "m^3/rev", "flow demand / (n eta_v)"),
        "motor_power_needed": (power, "W", "p * Q_th / (eta_v eta_m)"),
        "valve_pressure_drop": (dp_valve, "Pa", "p_s - p_L at the design load point"),
        "valve_flow_at_drop": (q_valve, "m^3/s", "q_N sqrt(dp / dp_N)"),
        "pressure_line_diameter": (d_pressure, "m", "sqrt(4 Q / (pi v)), pressure line"),
        "return_line_diameter": (d_return, "m", "return line"),
        "suction_line_diameter": (d_suction, "m", "suction line"),
        "hydraulic_stiffness": (K_h, "N/m", "K_h = 4 beta_e A_p^2 / V_t"),
        "omega_h": (math.sqrt(K_h / m_t), "rad/s", "sqrt(4 beta_e A_p^2 / (V_t m_t))"),
        "omega_h_with_load_spring": (
            math.sqrt((K_h + bench.load.stiffness) / m_t),
            "rad/s",
            "sqrt((K_h + K) / m_t)",
        ),
        "sensor_gain": (req.sensor_output_range / bench.sensor.range, "V/N", "U_max / F_range"),
        "amplifier_gain": (bench.amplifier.max_current / u_in, "A/V", "i_max / U_in"),
    }
    checks = [
        _check("load_pressure_within_2/3_supply", p_L, req.load_pressure_ratio * p_s, "Pa", "<="),
        _check("pump_flow_covers_demand", q_pump, q_demand, "m^3/s", ">="),
        _check("motor_power_sufficient", power, bench.pump.motor_power, "W", "<="),
        _check("valve_flow_covers_demand", q_valve, q_demand, "m^3/s", ">="),
        _check("relief_rated_flow_covers_pump", bench.relief.rated_flow, q_pump_th, "m^3/s", ">="),
        _check(
            "relief_range_covers_working_pressure", bench.relief.max_pressure, p_work, "Pa", ">="
        ),
        _check("force_reachable_at_rated_pressure", A_p * p_s, req.max_load, "N", ">="),
    ]
    if req.pipe_inner_diameter is not None and req.pipe_wall is not None:
        d_i, wall = req.pipe_inner_diameter, req.pipe_wall
        q["pipe_wall_needed"] = (p_pipe * d_i / (2 * sigma), "m", "Barlow: t = p d / (2 sigma/S)")
        q["pipe_velocity"] = (4 * q_pump / (math.pi * d_i**2), "m/s", "mean velocity, chosen pipe")
        checks += [
            _check(
                "pipe_diameter_keeps_velocity",
                q["pipe_velocity"][0],
                req.pressure_line_velocity,
                "m/s",
                "<=",
            ),
            _check("pipe_wall_holds_pressure", wall, q["pipe_wall_needed"][0], "m", ">="),
        ]
    else:
        q["pipe_wall_needed"] = (
            p_pipe * d_pressure / (2 * sigma),
            "m",
            "Barlow wall for the computed pressure-line diameter",
        )
    return {"quantities": q, "checks": checks, "cylinder_chosen": chosen}


def run(params: Params, ctx: StageContext) -> StageOutput:
    """Size the bench (areas, pressures, flows, pump, motor, pipes) and check each limit.

    Parameters
    ----------
    params : Params
        The stage's manifest keys (the requirements).
    ctx : hydrocli.stages.base.StageContext
        ``ctx.bench`` is the hardware to check.

    Returns
    -------
    hydrocli.stages.base.StageOutput
        Datasets ``quantities/<name>`` (SI, unit attribute) and ``checks/...``; ``results``
        with the same quantities, the checks and the cylinder chosen [m].
    """
    sized = size(params.requirements, ctx.bench)
    datasets = {
        f"quantities/{k}": Dataset(np.float64(v), u, d)
        for k, (v, u, d) in sized["quantities"].items()
    }
    checks = sized["checks"]
    datasets["checks/name"] = Dataset([c["name"] for c in checks], "", "design check")
    datasets["checks/passed"] = Dataset(np.array([c["passed"] for c in checks]), "", "1 = pass")
    datasets["checks/value"] = Dataset(np.array([c["value"] for c in checks]), "", "value")
    datasets["checks/limit"] = Dataset(np.array([c["limit"] for c in checks]), "", "limit")
    datasets["checks/margin"] = Dataset(
        np.array([c["margin"] for c in checks]),
        "",
        "limit - value (<=) or value - limit (>=); < 0 fails",
    )
    datasets["checks/unit"] = Dataset([c["unit"] for c in checks], "", "unit of value/limit")
    results = {
        **{k: v for k, (v, _, _) in sized["quantities"].items()},
        "cylinder_chosen": sized["cylinder_chosen"],
        "checks": checks,
        "checks_failed": [c["name"] for c in checks if not c["passed"]],
    }
    return StageOutput(datasets, results)


# --------------------------------------------------------------------------- presentation
_SHOW = (
    ("annulus_area", 1e6, "mm^2"),
    ("max_load_pressure", 1e-6, "MPa"),
    ("required_supply_pressure", 1e-6, "MPa"),
    ("flow_demand", 6e4, "L/min"),
    ("pump_flow", 6e4, "L/min"),
    ("motor_power_needed", 1e-3, "kW"),
    ("valve_flow_at_drop", 6e4, "L/min"),
    ("pressure_line_diameter", 1e3, "mm"),
    ("pipe_wall_needed", 1e3, "mm"),
    ("omega_h_with_load_spring", 1, "rad/s"),
    ("sensor_gain", 1e3, "mV/N"),
    ("amplifier_gain", 1e3, "mA/V"),
)


def summary_markdown(art: Any) -> str:
    """Markdown tables of the quantities and the design checks.

    Parameters
    ----------
    art : hydrocli.artefacts.Artefact
        The sizing stage's artefact.

    Returns
    -------
    str
    """
    r = art.results
    lines = ["# Sizing", "", "| quantity | value | unit |", "|---|---:|---|"]
    lines += [f"| {k} | {r[k] * s:.4g} | {u} |" for k, s, u in _SHOW if k in r]
    lines += ["", "| check | value | limit | margin | result |", "|---|---:|---:|---:|---|"]
    lines += [
        f"| {c['name']} | {c['value']:.4g} | {c['limit']:.4g} | {c['margin']:.3g} "
        f"{c['unit']} | {'pass' if c['passed'] else '**FAIL**'} |"
        for c in r["checks"]
    ]
    return "\n".join(lines) + "\n"


def figures(art: Any) -> dict[str, Figure]:
    """A check chart: each design check's margin relative to its limit.

    Parameters
    ----------
    art : hydrocli.artefacts.Artefact
        The sizing stage's artefact.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
    """
    r = art.results
    checks = r["checks"]
    fig = Figure(figsize=(8, 0.5 * len(checks) + 1.5), layout="constrained")
    ax = fig.add_subplot()
    rel = [100 * c["margin"] / abs(c["limit"]) if c["limit"] else 0.0 for c in checks]
    colors = ["tab:green" if c["passed"] else "tab:red" for c in checks]
    y = np.arange(len(checks))
    ax.barh(y, rel, color=colors)
    ax.set_yticks(y, [c["name"].replace("_", " ") for c in checks])
    ax.axvline(0, color="k", lw=0.8)
    ax.invert_yaxis()
    ax.set_xlabel("margin relative to limit [%]  (negative = check fails)")
    for yi, m in zip(y, rel, strict=True):
        ax.annotate(
            f"{m:+.0f} %",
            (m, yi),
            xytext=(4 if m >= 0 else -4, 0),
            textcoords="offset points",
            va="center",
            ha="left" if m >= 0 else "right",
            fontsize=8,
        )
    ax.set_title(
        f"Sizing checks, D = {r['bore'] * 1e3:.0f} mm, d = {r['rod'] * 1e3:.0f} mm\n"
        f"p_L at max load = {r['max_load_pressure'] * 1e-6:.2f} MPa",
        fontsize=10,
    )
    ax.margins(x=0.15)
    return {"checks": fig}
