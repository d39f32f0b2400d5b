"""Markdown summary of the ``identify`` stage (written beside its artefact by the runner)."""

from __future__ import annotations

from typing import Any

__all__ = ["summary_markdown"]


def _g(v: Any, spec: str = ".4g") -> str:
    return "—" if v is None else format(v, spec) if isinstance(v, int | float) else str(v)


def _checks(r: dict) -> list[str]:
    rows = ["| check | value | limit | result |", "|---|---|---|---|"]
    for c in r.get("checks") or []:
        verdict = "pass" if c["passed"] else "**FAIL**"
        rows.append(
            f"| {c['name']} | {_g(c['value'])} {c['unit']} | {c['kind']} {_g(c['limit'])} "
            f"| {verdict}: {c['message']} |"
        )
    for c in r.get("checks_not_evaluated") or []:
        rows.append(f"| {c['name']} | — | — | not evaluable: {c['reason']} |")
    return rows


def _audit(a: dict) -> list[str]:
    dc, band, rec = a.get("dc_gain", {}), a.get("band", {}), a.get("record", {})
    out = [
        f"- truth: {a.get('truth', '—')}",
        f"- validated band: {_g(band.get('low'))} to {_g(band.get('high'))} rad/s "
        f"({band.get('low_reason', '')} / {band.get('high_reason', '')})",
        f"- static gain: model {_g(dc.get('model'))}, linearisation {_g(dc.get('linearisation'))}"
        f" (ratio {_g(dc.get('ratio'), '.3g')}; over the record's 5-95 % force range "
        f"{_g((dc.get('linearisation_range') or [None])[0], '.3g')} to "
        f"{_g((dc.get('linearisation_range') or [None, None])[-1], '.3g')})",
        f"- loop crossover (the study's PID): model {_g(a.get('crossover', {}).get('model'))} "
        f"rad/s, linearisation {_g(a.get('crossover', {}).get('linearisation'))} rad/s",
    ]
    if "slowest_time_constant" in rec:
        out.append(
            f"- slowest time constant of the plant {_g(rec['slowest_time_constant'], '.3g')} s:"
            f" a record of about {_g(rec['record_needed'], '.3g')} s would see it "
            f"(estimation window {_g(rec['estimation_window'], '.3g')} s)"
        )
    err = a.get("errors") or {}
    if err:
        out.append(
            f"- over the band: magnitude error up to {_g(err['max_magnitude_error_db'], '.3g')}"
            f" dB, phase error up to {_g(err['max_phase_error_deg'], '.3g')} deg"
        )
    poles = a.get("poles", {})
    for name in ("model", "linearisation"):
        if name in poles:
            txt = ", ".join(
                f"{re:.4g}{im:+.4g}j" if im else f"{re:.4g}" for re, im in poles[name] if im >= 0
            )
            out.append(f"- poles, {name} [rad/s]: {txt}")
    return out


def summary_markdown(art: Any) -> str:
    """The stage's findings as Markdown: model, fits, audit against the truth, checks.

    Parameters
    ----------
    art : hydrocli.artefacts.Artefact
        The identify stage's artefact.
    """
    r = art.results
    fit = (r.get("fit_percent_final") or {}).get("validation", {}).get(r.get("initial"))
    lines = [
        "# identify",
        "",
        f"Model: {r.get('structure')}, free parameters {', '.join(r.get('free', []))} "
        f"(chosen by {r.get('parameters_source')}), from {r.get('model_source')}; "
        f"experiment: {(r.get('experiment') or {}).get('configuration')}.",
        "",
        *(f"- {k} = {v:.4g}" for k, v in (r.get("parameters") or {}).items()),
        *(
            f"- {c['fixed']} fixed at its nominal {c['value']:.4g}: confounded with "
            f"{c['pair'][0]} (correlation {c['correlation']:+.4f})"
            for c in r.get("confounded") or []
        ),
        f"- validation fit: {_g(fit, '.1f')} %",
        "",
        "## Audit",
        "",
        *_audit(r.get("audit") or {}),
        "",
        "## Checks",
        "",
        *_checks(r),
        "",
    ]
    warnings = r.get("warnings") or []
    lines += ["## Warnings", "", *(f"- {w}" for w in warnings or ["none"]), ""]
    return "\n".join(lines)
