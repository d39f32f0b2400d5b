"""The sizing stage's Markdown summary (``sizing.md`` beside its artefact)."""

from __future__ import annotations

from typing import Any

__all__ = ["summary_markdown"]

_SHOW = (
    ("annulus_area", 1e6, "mm^2"),
    ("max_load_pressure", 1e-6, "MPa"),
    ("required_supply_pressure", 1e-6, "MPa"),
    ("flow_demand", 6e4, "L/min"),
    ("pump_flow", 6e4, "L/min"),
    ("motor_power_needed", 1e-3, "kW"),
    ("valve_pressure_drop", 1e-6, "MPa"),
    ("valve_flow_at_drop", 6e4, "L/min"),
    ("pressure_line_diameter", 1e3, "mm"),
    ("pipe_wall_needed", 1e3, "mm"),
    ("omega_h_with_load_spring", 1, "rad/s"),
    ("force_bandwidth_valve_allows", 1, "Hz"),
    ("sensor_gain", 1e3, "mV/N"),
    ("amplifier_gain", 1e3, "mA/V"),
)


def _value(x: Any) -> str:
    return "n/a" if x is None else f"{x:.4g}"


def summary_markdown(art: Any) -> str:
    """Markdown tables of the requirements, the quantities and the design checks."""
    r = art.results
    lines = ["# Sizing", ""]
    req = r.get("requirements") or {}
    if req:
        lines += ["| requirement | value | unit | from |", "|---|---:|---|---|"]
        lines += [f"| {k} | {v['value']:.4g} | {v['unit']} | {v['from']} |" for k, v in req.items()]
        lines.append("")
    lines += ["| quantity | value | unit |", "|---|---:|---|"]
    lines += [f"| {k} | {r[k] * s:.4g} | {u} |" for k, s, u in _SHOW if k in r]
    lines += ["", "| check | value | limit | margin | result |", "|---|---:|---:|---:|---|"]
    lines += [
        f"| {c['name']} | {_value(c['value'])} | {_value(c['limit'])} | {_value(c['margin'])} "
        f"{c['unit']} | {'pass' if c['passed'] else '**FAIL**'} |"
        for c in r["checks"]
    ]
    failed = [c for c in r["checks"] if not c["passed"]]
    if failed:
        lines += ["", "Failed:", ""] + [f"- {c['name']}: {c.get('message', '')}" for c in failed]
    return "\n".join(lines) + "\n"
