"""Markdown summary of the ``datagen`` stage (written beside its artefact by the runner)."""

from __future__ import annotations

from typing import Any

__all__ = ["summary_markdown"]


def _g(v: Any, spec: str = ".4g") -> str:
    return "—" if v is None else format(v, spec) if isinstance(v, int | float) else str(v)


def _rules(r: dict) -> list[str]:
    rules = r.get("record_rules")
    if not rules:
        return []
    out = [
        "",
        "## Experiment from the bench",
        "",
        f"Linearisation at the operating point: slowest time constant "
        f"{_g(rules.get('slowest_time_constant'), '.3g')} s, loop crossover "
        f"{_g(rules.get('crossover'), '.4g')} rad/s ({rules.get('crossover_source', '')}), "
        f"static gain {_g(rules.get('dc_gain'), '.4g')} V/V.",
        "",
        "| value | used | source | rule |",
        "|---|---|---|---|",
    ]
    for key in ("duration", "sample_time", "hold", "levels"):
        e = rules.get(key) or {}
        used = e.get("value", "—")
        rule = e.get("rule") or f"derived would be {_g(e.get('derived'))}"
        out.append(f"| {key} | {_g(used)} | {e.get('source', '—')} | {rule} |")
    band = r.get("excitation_band") or {}
    out.append("")
    out.append(
        f"Excitation band {_g(band.get('low'), '.3g')} to {_g(band.get('high'), '.4g')} rad/s."
    )
    return out


def _checks(r: dict) -> list[str]:
    rows = ["", "## Checks", "", "| check | value | limit | result |", "|---|---|---|---|"]
    for c in r.get("checks") or []:
        verdict = "pass" if c["passed"] else "**FAIL**"
        rows.append(
            f"| {c['name']} | {_g(c['value'], '.3g')} {c['unit']} | {c['kind']} "
            f"{_g(c['limit'])} | {verdict}: {c['message']} |"
        )
    return rows if r.get("checks") else []


def summary_markdown(artefact: Any) -> str:
    """The record in a few lines of Markdown: how it was made, from what, and its checks."""
    r = artefact.results
    f = r.get("force", {})
    lines = [
        "# datagen",
        "",
        f"- source: {r.get('source')}"
        + (f", {r.get('loop')}" if r.get("loop") else "")
        + (f" (file {r.get('file')})" if r.get("file") else ""),
        f"- {r.get('samples')} samples at {_g(r.get('sample_time'))} s ({_g(r.get('duration'))} s)",
        f"- force {_g(f.get('min'))} to {_g(f.get('max'))} N (mean {_g(f.get('mean'))} N)",
    ]
    return "\n".join(lines + _rules(r) + _checks(r)) + "\n"
