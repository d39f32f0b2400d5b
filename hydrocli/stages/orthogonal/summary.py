"""The orthogonal test in words: the K/k/R table as text (CLI) and the stage's Markdown summary.

Everything here reads only the stage's ``results`` (and the artefact's factor order), so it
works on a fresh run and on an artefact read back.
"""

from __future__ import annotations

from typing import Any

__all__ = ["format_table", "summary_markdown"]


def format_table(results: dict[str, Any], response: str | None = None) -> str:
    """The K/k/R table of one response (default the ``rank_by`` one) as text."""
    resp = response or results["rank_by"]
    entry = results["responses"][resp]
    names = list(entry["R"])
    nlev = max(len(v) for v in entry["K"].values())
    width = max(10, *(len(n) + 2 for n in names))
    lines = [
        f"range analysis of {resp}"
        + (f" [{entry['unit']}]" if entry["unit"] else "")
        + f" ({entry['n_valid']} runs)",
        " " * 6 + "".join(f"{n:>{width}}" for n in names),
    ]
    for key in ("K", "k"):
        for i in range(nlev):
            row = [entry[key][n][i] if i < len(entry[key][n]) else None for n in names]
            lines.append(f"{key}{i + 1:<5}" + "".join(_fmt(v, width) for v in row))
    lines.append(f"{'R':<6}" + "".join(_fmt(entry["R"][n], width) for n in names))
    lines.append(f"{'best':<6}" + "".join(f"{entry['best_level'][n]:>{width}}" for n in names))
    lines.append(f"ranking: {' > '.join(entry['ranking'])}")
    an = entry.get("anova") or {}
    if "contribution" in an:
        lines.append(
            "ANOVA: "
            + ", ".join(
                f"{n} {an['contribution'][n]:.1f} %"
                + (" (pooled)" if n in an["pooled"] else _fmt_f(an["F"][n]))
                for n in names
            )
            + f"; error dof {an['dof_error']}"
        )
    elif an:
        lines.append(f"ANOVA skipped: {an.get('skipped')}")
    lines.append(
        f"selected: {', '.join(results['selected'])} "
        f"({results.get('selection_source', 'range')}"
        + (f": {results['fallback_rule']}" if results.get("fallback_rule") else "")
        + ")"
    )
    if results.get("conclusion") == "no conclusion":
        lines.append(f"no conclusion: {results.get('conclusion_reason', '')}")
    lines += [f"check failed: {c['message']}" for c in results.get("checks", []) if not c["passed"]]
    lines += [f"warning: {w}" for w in results.get("warnings", [])]
    return "\n".join(lines)


def summary_markdown(art: Any) -> str:
    """Markdown summary: design, K/k/R table and ANOVA of the ranking response, ranking and
    selection, flagged runs and warnings.
    """
    r = art.results
    resp = r["rank_by"]
    e = r["responses"][resp]
    names = [str(n) for n in art["design/factors"]]  # results come back with sorted keys
    unit = f" [{e['unit']}]" if e["unit"] else ""
    lines = [
        f"# Orthogonal test ({r.get('array', 'table')}, {r['runs']} runs, {r['mode']})",
        "",
        f"## Range analysis of {resp}{unit}",
        "",
        "| | " + " | ".join(names) + " |",
        "|---|" + "---:|" * len(names),
    ]
    nlev = max(len(v) for v in e["K"].values())
    for key in ("K", "k"):
        for i in range(nlev):
            cells = [e[key][n][i] if i < len(e[key][n]) else None for n in names]
            lines.append(f"| {key}{i + 1} | " + " | ".join(_md(v) for v in cells) + " |")
    lines.append("| R | " + " | ".join(_md(e["R"][n]) for n in names) + " |")
    lines.append("| best level | " + " | ".join(str(e["best_level"][n]) for n in names) + " |")
    lines += [
        "",
        f"Ranking: {' > '.join(r['ranking'])}; selected for identification: "
        f"**{', '.join(r['selected'])}**"
        + (
            f" ({', '.join(r['not_selected_confounded'])} skipped: gain-only, confounded)"
            if r.get("not_selected_confounded")
            else ""
        ),
    ]
    an = e.get("anova") or {}
    if "contribution" in an:
        lines += ["", "| ANOVA | SS | F | p | contribution % |", "|---|---:|---:|---:|---:|"]
        for n in names:
            pooled = n in an["pooled"]
            lines.append(
                f"| {n}{' (pooled)' if pooled else ''} | {_md(an['SS'][n])} | "
                f"{_md(an['F'][n])} | {_md(an['p'][n])} | {an['contribution'][n]:.1f} |"
            )
        lines.append(f"| error | {_md(an['SS_error'])} | dof {an['dof_error']} | | |")
    elif an:
        lines += ["", f"ANOVA skipped: {an.get('skipped')}"]
    for k, runs in (r.get("flags") or {}).items():
        if runs:
            lines.append(f"\n{k.replace('_', ' ')} runs: {', '.join(map(str, runs))}")
    lines += _conclusion_md(r) + _sensitivity_md(r, names) + _checks_md(r)
    lines += [f"\nWarning: {w}" for w in r.get("warnings", [])]
    return "\n".join(lines) + "\n"


def _conclusion_md(r: dict[str, Any]) -> list[str]:
    out = ["", "## Conclusion", ""]
    if r.get("conclusion") == "no conclusion":
        out.append(f"**No conclusion**: {r.get('conclusion_reason', '')}.")
        out.append(
            f"Identify gets the fallback **{', '.join(r['selected'])}** "
            f"({r.get('fallback_rule', '')}), not the range selection "
            f"{', '.join(r.get('selected_by_range') or [])}."
        )
    else:
        out.append(f"Selected for identification by range: **{', '.join(r['selected'])}**.")
    rob = r.get("robustness") or {}
    if "same" in rob:
        out.append(
            f"\nRobustness: the same selection in {100 * rob['same']:.0f} % of "
            f"{rob['assignments']} factor-to-column assignments of {rob['array']} "
            f"(threshold {100 * rob['threshold']:g} %); selections: "
            + ", ".join(f"{k} {v}" for k, v in rob["selections"].items())
        )
    elif rob:
        out.append(f"\nRobustness not evaluated: {rob.get('skipped')}")
    sp = r.get("spread") or {}
    if sp.get("used", 1.0) < 1.0:
        out.append(f"\nSpread: {sp['reason']}.")
    return out


def _sensitivity_md(r: dict[str, Any], names: list[str]) -> list[str]:
    sens = r.get("sensitivity")
    if not sens:
        return []
    resp = r["rank_by"]
    e = r["responses"][resp]
    d = sens["per_response"][resp]
    out = [
        "",
        f"## R beside the local sensitivity d {resp} / d ln p at nominal",
        "",
        "| factor | R | d/d ln p | predicted R |",
        "|---|---:|---:|---:|",
    ]
    for n in names:
        out.append(f"| {n} | {_md(e['R'][n])} | {_md(d[n])} | {_md(sens['predicted_R'][n])} |")
    for group in sens.get("acting_as_one") or []:
        out += [
            "",
            f"**{', '.join(group)} act as one** on this step response: their sensitivities, as "
            "time series, are parallel, so the ranking cannot say which of them to identify "
            "(the identify stage's identifiability analysis, on its own record, does).",
        ]
    return out


def _checks_md(r: dict[str, Any]) -> list[str]:
    checks = r.get("checks") or []
    if not checks:
        return []
    out = ["", "## Checks", "", "| check | value | limit | passed | |", "|---|---:|---:|---|---|"]
    for c in checks:
        out.append(
            f"| {c['name']} | {_md(c['value'])} {c['unit']} | {c['kind']} {_md(c['limit'])} | "
            f"{'yes' if c['passed'] else '**no**'} | {c['message']} |"
        )
    return out


def _md(v: float | None) -> str:
    return "-" if v is None else f"{v:.4g}"


def _fmt(v: float | None, width: int) -> str:
    return f"{'nan':>{width}}" if v is None else f"{v:>{width}.5g}"


def _fmt_f(F: float | None) -> str:
    return "" if F is None else f" (F {F:.3g})"
