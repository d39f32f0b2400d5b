"""Markdown summary of the ``bench`` stage."""

from __future__ import annotations

import math
from typing import Any

__all__ = ["summary_markdown"]


def summary_markdown(artefact: Any) -> str:
    """The bench table, tune's prediction beside the bench, and the checks (Markdown)."""
    r = artefact.results
    lines = [
        f"# bench ({r.get('target')}, {r.get('rate', 0):g} Hz)",
        "",
        "| controller | settling [s] | band [%] | overshoot [%] | overruns |",
        "|---|---|---|---|---|",
    ]
    for row in r.get("table", []):
        name = row["controller"]
        s = r["controllers"][name]
        step = s.get("step") or {}
        over = "tripped" if s.get("tripped") else _fmt(row["overshoot"])
        band = step.get("settling_band")
        lines.append(
            f"| {name} | {_fmt(step.get('settling_time', row['settling_time_2']))} | "
            f"{_fmt(None if band is None else 100 * band)} | {over} | "
            f"{s.get('timing', {}).get('overruns', '-')} |"
        )
    if r.get("versus"):
        lines += ["", *_versus(r)]
    if r.get("checks"):
        lines += ["", "| check | passed | cause | message |", "|---|---|---|---|"]
        for c in r["checks"]:
            lines.append(
                f"| {c['name']} | {'yes' if c['passed'] else 'NO'} | {c.get('cause', '')} | "
                f"{_cell(c['message'])} |"
            )
    lines.append("")
    return "\n".join(lines)


def _versus(r: dict[str, Any]) -> list[str]:
    """Tune's prediction beside the bench, per controller and metric (first step)."""
    passed = {c["name"]: c["passed"] for c in r.get("checks", [])}
    out = [
        "## Tune's prediction beside the bench (first step)",
        "",
        "| controller | metric | tune's model | linearisation | bench | difference | check |",
        "|---|---|---|---|---|---|---|",
    ]
    for v in r["versus"]:
        ok = passed.get(f"{v['controller']}_{v['metric']}_vs_tune")
        verdict = "-" if ok is None else ("passed" if ok else "FAILED")
        out.append(
            f"| {v['controller']} | {v['metric']} [{v['unit']}] | {_fmt(v['predicted'])} | "
            f"{_fmt(v['linearised'])} | {_fmt(v['bench'])} | {_fmt(v['difference'])} | "
            f"{verdict} |"
        )
    return out


def _cell(text: str) -> str:
    """Text for a Markdown table cell (a literal | would end the cell)."""
    return str(text).replace("|", "\\|")


def _fmt(v: Any) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.3g}"
