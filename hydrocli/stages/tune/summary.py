"""Markdown summary of the ``tune`` stage."""

from __future__ import annotations

import math
from typing import Any

__all__ = ["summary_markdown"]


def summary_markdown(art: Any) -> str:
    """The metrics table, the BP-PID's online-learning effect and robustness, as Markdown.

    Parameters
    ----------
    art : hydrocli.artefacts.Artefact
        The tune stage's artefact.

    Returns
    -------
    str
    """
    r = art.results
    lines = [
        f"# tune: {r['model']['source']} model, Ts = {r['sample_time']:g} s",
        "",
        "| scenario | controller | segment | t_s [s] | band [%] | t_s 5 % [s] | overshoot [%] "
        "| IAE [V s] | effort [V s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in r["table"]:
        band = row.get("settling_band")
        lines.append(
            f"| {row['scenario']} | {row['controller']} | {row['segment']} | "
            f"{_fmt(row.get('settling_time', row['settling_time_2']), 'not settled')} | "
            f"{_fmt(None if band is None else 100 * band)} | "
            f"{_fmt(row['settling_time_5'], 'not settled')} | "
            f"{_fmt(row['overshoot'])} | {_fmt(row['iae'])} | "
            f"{_fmt(row['control_effort'])} |"
        )
    if r.get("checks"):
        lines += ["", *_checks(r)]
    if "bppid_credit" in r:
        lines += ["", *_credit(r["bppid_credit"])]
    if "bppid_learning" in r:
        lines += [
            "",
            "## BP-PID online learning vs the same network frozen (whole-run IAE)",
            "",
            "| scenario | IAE learning | IAE frozen | change [%] |",
            "|---|---|---|---|",
        ]
        for sc, v in r["bppid_learning"].items():
            lines.append(
                f"| {sc} | {_fmt(v['iae_learning'])} | {_fmt(v['iae_frozen'])} | "
                f"{_fmt(v['improvement_percent'])} |"
            )
    if "robustness" in r:
        lines += ["", *_robustness(r["robustness"])]
    return "\n".join(lines) + "\n"


def _checks(r: dict[str, Any]) -> list[str]:
    """Tune's loop checks: every one with its verdict, cause and message."""
    lim = (r.get("loop") or {}).get("limits") or {}
    out = [
        "## Loop checks",
        "",
        f"Settling within {_fmt(lim.get('settling_time_max'))} s "
        f"({lim.get('settling_time_max_basis', '')}), gain margin >= "
        f"{_fmt(lim.get('gain_margin_min'))} dB, phase margin >= "
        f"{_fmt(lim.get('phase_margin_min'))} deg, on tune's model and (simulated run) on the "
        "bench's linearisation at each scenario's load.",
        "",
        "| check | value | limit | passed | cause | message |",
        "|---|---|---|---|---|---|",
    ]
    for c in r["checks"]:
        out.append(
            f"| {c['name']} | {_fmt(c['value'])} {c['unit']} | {c['kind']} "
            f"{_fmt(c['limit'])} {c['unit']} | {'yes' if c['passed'] else 'NO'} | "
            f"{c.get('cause', '')} | {_cell(c['message'])} |"
        )
    return out


def _robustness(rob: dict[str, Any]) -> list[str]:
    """Settling, overshoot and the margins' p5 / median / p95 over the drawn plants."""
    out = [
        f"## Robustness: {rob['draws']} plants ({rob.get('drawn_from', rob['distribution'])}, "
        f"{rob['scenario']})",
        "",
        "| controller | t_s median [s] | t_s p95 [s] | overshoot median [%] | "
        "overshoot p95 [%] | settled | GM p5 / p50 / p95 [dB] | PM p5 / p50 / p95 [deg] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    margins = rob.get("margins", {})
    for name, s in rob["summary"].items():
        st, ov = s["settling_time"], s["overshoot"]
        m = margins.get(name)
        gm = _fmt(m["gain_margin_db"]) if m else "- (time-varying gains)"
        pm = _fmt(m["phase_margin_deg"]) if m else "-"
        out.append(
            f"| {name} | {_fmt(st['median'])} | {_fmt(st['p95'])} | "
            f"{_fmt(ov['median'])} | {_fmt(ov['p95'])} | "
            f"{100 * s['settled_fraction']:.0f} % | {gm} | {pm} |"
        )
    if rob.get("sources"):
        out += ["", "| parameter | spread from |", "|---|---|"]
        out += [f"| {n} | {'; '.join(v)} |" for n, v in rob["sources"].items()]
    for c in rob.get("checks", []):
        out += ["", f"- {'pass' if c['passed'] else '**FAIL**'} {c['name']}: {c['message']}"]
    return out


def _credit(c: dict[str, Any]) -> list[str]:
    """The headline and the variants' statistics over the seeded networks."""
    out = [
        "## BP-PID: its initial gains and its learning, apart",
        "",
        c["headline"],
        "",
        f"{c['scenario']}, mean +/- sd over {c['seeds']} seeded networks (seed 0 in brackets):",
        "",
        "| controller | t_s 2 % [s] | overshoot [%] | IAE |",
        "|---|---|---|---|",
    ]
    if c.get("pid"):
        p = c["pid"]
        out.append(
            f"| manifest PID | {_fmt(p['settling_time_2'], 'not settled')} | "
            f"{_fmt(p['overshoot'])} | {_fmt(p['iae'])} |"
        )
    names = {
        "learning": "BP-PID, learning",
        "frozen": "same network, frozen",
        "initial_gains": "fixed PID at its initial gains",
    }
    for v, label in names.items():
        st, s0 = c["variants"][v], c["seed0"][v]
        cells = [
            f"{_fmt(st[m]['mean'])} +/- {_fmt(st[m]['std'])} ({_fmt(s0[m])})"
            for m in ("settling_time_2", "overshoot", "iae")
        ]
        out.append(f"| {label} | " + " | ".join(cells) + " |")
    return out


def _cell(text: str) -> str:
    """Text for a Markdown table cell (a literal | would end the cell)."""
    return str(text).replace("|", "\\|")


def _fmt(v: Any, nan: str = "n/a") -> str:
    if v is None:
        return "-"
    if isinstance(v, list):
        return " / ".join(_fmt(x) for x in v)
    if isinstance(v, float):
        return nan if math.isnan(v) else f"{v:.4g}"
    return str(v)
