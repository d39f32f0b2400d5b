"""Markdown summary of the ``bench`` stage."""

from __future__ import annotations

import math
from typing import Any

__all__ = ["summary_markdown"]


def summary_markdown(artefact: Any) -> str:
    """The bench table (first-step settling, overshoot, tune's prediction, overruns) and the
    checks.

    Parameters
    ----------
    artefact : hydrocli.artefacts.Artefact
        The bench stage's artefact.

    Returns
    -------
    str
        Markdown: one row per controller with settling time [s], overshoot [%], predicted
        overshoot [%] and overruns; then every check with its verdict.
    """
    r = artefact.results
    lines = [
        f"# bench ({r.get('target')}, {r.get('rate', 0):g} Hz)",
        "",
        "| controller | settling 2 % [s] | overshoot [%] | predicted by tune [%] | "
        "on the linearisation [%] | overruns |",
        "|---|---|---|---|---|---|",
    ]
    pred = r.get("predicted") or {}
    for row in r.get("table", []):
        name = row["controller"]
        s = r["controllers"][name]
        p = pred.get(name, {})
        over = "tripped" if s.get("tripped") else _fmt(row["overshoot"])
        lines.append(
            f"| {name} | {_fmt(row['settling_time_2'])} | {over} | "
            f"{_fmt(p.get('model', {}).get('overshoot'))} | "
            f"{_fmt(p.get('linearised', {}).get('overshoot'))} | "
            f"{s.get('timing', {}).get('overruns', '-')} |"
        )
    if r.get("checks"):
        lines += ["", "| check | passed | message |", "|---|---|---|"]
        for c in r["checks"]:
            lines.append(f"| {c['name']} | {'yes' if c['passed'] else 'NO'} | {c['message']} |")
    lines.append("")
    return "\n".join(lines)


def _fmt(v: Any) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.3g}"
