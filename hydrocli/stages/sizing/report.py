"""The sizing stage's section of the report: the cylinder, pump, valve and line sized, the
requirements they follow from and the design checks, in engineering units."""

from __future__ import annotations

from hydrocli.rows import LPM, MPa, Row, StageReport, Table, fmt

__all__ = ["REPORT"]

#: SI unit of a design check -> (display unit, scale from SI): engineering units in tables.
ENGINEERING = {
    "Pa": ("MPa", MPa),
    "m^3/s": ("L/min", LPM),
    "W": ("kW", 1e-3),
    "m": ("mm", 1e3),
    "m^2": ("mm²", 1e6),
    "m/s": ("m/s", 1.0),
    "m^3/rev": ("cm³/rev", 1e6),
}


def checks_table(r: dict) -> Table | None:
    """The design checks, values and limits in engineering units."""
    checks = r.get("checks")
    if not isinstance(checks, list):
        return None
    rows = []
    for c in checks:
        si = str(c.get("unit", ""))
        unit, scale = ENGINEERING.get(si, (si, 1.0))
        rows.append(
            [
                str(c.get("name", "")).replace("_", " "),
                fmt(c.get("value"), scale, ".4g", unit),
                f"{c.get('kind', '')} {fmt(c.get('limit'), scale, '.4g', unit)}",
                fmt(c.get("margin"), scale, ".3g", unit),
                "pass" if c.get("passed") else "FAIL",
            ]
        )
    return Table(
        "Design checks",
        ["check", "value", "limit", "margin", "result"],
        rows,
        "values in engineering units (the artefact keeps SI: Pa, m³/s, W, m)",
    )


def requirements_table(r: dict) -> Table | None:
    """The requirements the design follows from, and where each comes from."""
    req = r.get("requirements")
    if not isinstance(req, dict):
        return None
    shown = {"N": (1e-3, "kN"), "Pa": (MPa, "MPa"), "m": (1e3, "mm")}
    rows = []
    for k, v in req.items():
        if not isinstance(v, dict):
            continue
        scale, unit = shown.get(v.get("unit", ""), (1.0, v.get("unit", "")))
        rows.append(
            [k.replace("_", " "), fmt(v.get("value"), scale, unit=unit), str(v.get("from"))]
        )
    return Table("Requirements", ["requirement", "value", "from"], rows)


REPORT = StageReport(
    "Design sizing",
    rows=(
        Row("bore", "piston diameter D", "mm", 1e3),
        Row("rod", "rod diameter d", "mm", 1e3),
        Row("annulus_area", "annulus area A_p", "mm²", 1e6),
        Row("max_load_pressure", "load pressure p_L at max load", "MPa", MPa),
        Row("required_supply_pressure", "supply pressure p_L / (2/3)", "MPa", MPa),
        Row("flow_demand", "flow demand", "L/min", LPM),
        Row("pump_flow", "pump flow", "L/min", LPM),
        Row("motor_power_needed", "motor power needed", "kW", 1e-3),
        Row("valve_pressure_drop", "valve drop p_s - p_L at max load", "MPa", MPa),
        Row("valve_flow_at_drop", "valve flow at that drop", "L/min", LPM),
        Row("pressure_line_diameter", "pressure-line diameter", "mm", 1e3),
        Row("omega_h_with_load_spring", "ω_h (with load spring)", "rad/s"),
        Row(
            "force_bandwidth_valve_allows",
            "force-loop bandwidth the valve allows",
            "Hz",
            spec=".3g",
        ),
        Row("sensor_gain", "sensor gain K_fF", "mV/N", 1e3),
        Row("amplifier_gain", "amplifier gain K_a", "mA/V", 1e3),
        Row("checks_failed", "failed checks"),
    ),
    tables=(requirements_table, checks_table),
)
