"""The pressure sweep's Markdown summary (``pressure_sweep.md`` beside its artefact)."""

from __future__ import annotations

from typing import Any

__all__ = ["summary_markdown"]


def _mpa(x: Any) -> str:
    return "n/a" if x is None else f"{x / 1e6:.4g} MPa"


def _kw(x: Any) -> str:
    return "n/a" if x is None else f"{x / 1e3:.3g} kW"


def summary_markdown(art: Any) -> str:
    """The optimum, its verdict, the pressure passed on, and the checks."""
    r = art.results
    v = r.get("optimum_verdict") or {}
    lines = [
        "# Pressure sweep",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| swept | {_mpa(min(art['pressures']))} to {_mpa(max(art['pressures']))} |",
        f"| recommended ({r.get('recommend', 'n/a')}) | {_mpa(r.get('recommended_pressure'))} |",
        *(
            f"| {k} | {_mpa(v.get('pressure'))}: {v.get('reason', '')} |"
            for k, v in (r.get("recommendations") or {}).items()
        ),
        f"| hydraulic power there / at the top | "
        f"{_kw((r.get('hydraulic_power') or {}).get('at_recommended'))} / "
        f"{_kw((r.get('hydraulic_power') or {}).get('at_highest'))} |",
        f"| fitted-minimum criterion (degree {r['degree']}, {r['criterion']}) | "
        f"{_mpa(r['optimal_pressure'])} |",
        f"| verdict | {v.get('verdict', 'n/a')}: {v.get('reason', '')} |",
        f"| raw best swept point | {_mpa(r['raw_best_pressure'])} |",
        f"| operating pressure passed on | {_mpa(r.get('operating_pressure'))} "
        f"(relief setting {_mpa(r.get('relief_setting'))}) |",
        f"| rule | {r.get('operating_pressure_rule', '')} |",
        "",
        "| check | value | limit | result | message |",
        "|---|---:|---:|---|---|",
    ]
    lines += [
        f"| {c['name']} | {c['value']} | {c['limit']} | "
        f"{'pass' if c['passed'] else '**FAIL**'} | {c.get('message', '')} |"
        for c in r.get("checks", [])
    ]
    return "\n".join(lines) + "\n"
