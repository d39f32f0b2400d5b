"""The report's Markdown summary (``report.md``): the same tables, figures linked by path."""

from __future__ import annotations

from hydrocli.report import overview
from hydrocli.report.claims import misprint_rows, verdict_counts
from hydrocli.report.collect import NOT_IN_MANIFEST, Report, StageSection
from hydrocli.report.spec import PaperComparison, Table

__all__ = ["table", "render"]


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    """A GitHub-flavoured Markdown table.

    Parameters
    ----------
    header : list of str
        Column headings.
    rows : list of list of str
        Cells.

    Returns
    -------
    list of str
        Its lines.
    """
    lines = [
        "| " + " | ".join(map(_cell, header)) + " |",
        "|" + "|".join("---" for _ in header) + "|",
    ]
    lines += ["| " + " | ".join(map(_cell, r)) + " |" for r in rows]
    return lines + [""]


def _state(s: StageSection) -> str:
    return s.state if s.ran else (NOT_IN_MANIFEST if s.state == NOT_IN_MANIFEST else "not run")


def _cmp(c: PaperComparison, stage: bool) -> list[str]:
    row = [c.label, c.paper, c.ours, c.delta, c.verdict, c.note]
    return ([c.stage.replace("_", "-")] if stage else []) + row


def render(report: Report) -> str:
    """The summary as Markdown text (deterministic).

    Parameters
    ----------
    report : Report
        What :func:`hydrocli.report.collect.collect` gathered.

    Returns
    -------
    str
        The paper comparison is included only when ``report.reference`` is ``"paper"``.
    """
    out = [f"# hydrocli report: {report.experiment}", ""]
    if report.description:
        out += [report.description, ""]
    out += ["Open `report.html` (beside this file) for the full report with embedded figures.", ""]
    out += ["## Overview", ""]
    if report.reference == "paper":
        out += table(
            ["stage", "what", "state", "why", "paper"],
            [
                [s.cli, s.title, _state(s), overview.why(s), s.paper_section]
                for s in report.sections
            ],
        )
        out += _overview_checks(report)
        out += [
            "## Paper comparison",
            "",
            "Every number the paper reports beside this run's; the paper's values are "
            "references only.",
            "",
        ]
        out += table(
            ["stage", "quantity", "paper", "this run", "Δ", "verdict", "why they differ"],
            [_cmp(c, True) for c in report.comparisons],
        )
        out += _errata(report)
    else:
        out += table(
            ["stage", "what", "state", "why"],
            [[s.cli, s.title, _state(s), overview.why(s)] for s in report.sections],
        )
        out += _overview_checks(report)
    out += ["## Provenance", ""]
    out += table(
        ["", ""],
        [
            ["manifest", f"`{report.manifest}`" + (" (built-in)" if report.builtin else "")],
            ["manifest sha256", f"`{report.manifest_digest}`"],
            ["seed", str(report.seed)],
            ["hydrocli version", report.version],
            ["environment", ", ".join(f"{k} {v}" for k, v in report.environment.items())],
        ],
    )
    out += table(
        ["stage", "artefact", "sha256", "params hash", "inputs"],
        [
            [
                s.cli,
                f"`{s.artefact}`",
                f"`{s.digest[:16]}`",
                f"`{s.provenance.get('params_hash', '')}`",
                ", ".join(
                    f"{k} `{str(v)[:16]}`"
                    for k, v in sorted((s.provenance.get("inputs") or {}).items())
                )
                or "—",
            ]
            for s in report.sections
            if s.ran
        ],
    )
    for s in report.sections:
        out += _section(s)
    return "\n".join(out).rstrip() + "\n"


def _overview_checks(report: Report) -> list[str]:
    """The verdict, every failed check, and the operating pressure's chain."""

    v = overview.verdict(report.sections)
    out = [f"**Verdict: {v.state}** — {v.text}", ""]
    found = overview.warnings(report.sections)
    if found:
        out += ["**Warnings: failed checks**", ""]
        out += table(
            ["stage", "check", "value", "threshold", "what it means"], [w.row() for w in found]
        )
    rows = overview.chain(report.sections)
    if rows:
        out += ["**Operating pressure through the study**", ""]
        out += table(["stage", "supply pressure", "relief setting", "from", "how"], rows)
    return out


def _errata(report: Report) -> list[str]:
    """The paper's misprints together, then every claim with this run's verdict."""

    counts = ", ".join(f"{n} {v}" for v, n in verdict_counts(report.claims).items())
    out = ["## Errata and claims", "", "**Misprints and inconsistencies**", ""]
    out += table(["where", "kind", "printed", "corrected", "why"], misprint_rows())
    out += [
        f"**Claims, one by one** ({counts}; also `claims.csv` and `claims.json` beside this file)",
        "",
    ]
    return out + table(
        ["claim", "place", "this run", "verdict", "reason"],
        [[r.claim, r.where, r.measured, r.verdict, r.reason] for r in report.claims],
    )


def _section(s: StageSection) -> list[str]:
    out = [f"## {s.title} (`{s.cli}`): {_state(s)}", ""]
    if s.paper_section:
        out += [f"Paper: {s.paper_section}.", ""]
    if s.summary:
        out += [s.summary.replace("``", "`"), ""]
    if not s.ran:
        return out + [f"Not run: {s.reason}.", ""]
    if s.state != "up-to-date":
        out += [f"Stale: {s.reason}; shown as last run.", ""]
    if s.rows:
        out += table(["quantity", "value"], [list(r) for r in s.rows])
    for t in s.tables:
        out += _table(t)
    if s.comparisons:
        out += ["Beside the paper:", ""]
        out += table(
            ["quantity", "paper", "this run", "Δ", "verdict", "why they differ"],
            [_cmp(c, False) for c in s.comparisons],
        )
    for name, path in s.figure_files.items():
        out += [f"![{s.cli}: {name}]({path})", ""]
    return out


def _table(t: Table) -> list[str]:
    return [f"**{t.title}**", ""] + table(t.header, t.rows) + ([t.note, ""] if t.note else [])
