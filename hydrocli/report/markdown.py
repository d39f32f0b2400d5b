"""The report's Markdown summary (``report.md``): the same tables, figures linked by path."""

from __future__ import annotations

import re
from urllib.parse import quote

from hydrocli.report import overview
from hydrocli.report.claims import misprint_rows, verdict_counts
from hydrocli.report.collect import NOT_IN_MANIFEST, Report, StageSection
from hydrocli.report.paper_rows import PaperComparison
from hydrocli.rows import Table

__all__ = ["table", "render", "Markdown", "md_text", "md_code", "md_url"]


class Markdown(str):
    """Text that is Markdown already (a table cell :func:`table` does not escape)."""


def md_text(text: object) -> str:
    """Plain text (from a manifest, an artefact or a file name) as Markdown that shows it and
    nothing else: no HTML (``<`` as an entity), no link or image (``[``, ``]`` escaped), no
    code span, no table cell break, one line."""
    out = re.sub(r"\s+", " ", str(text)).replace("\\", "\\\\")
    out = re.sub(r"&(?=#?\w+;)", "&amp;", out)  # an entity would be decoded
    out = re.sub(r"<(?=[A-Za-z/!?])", "&lt;", out)  # what would open a tag, comment or link
    for c in "[]`|":
        out = out.replace(c, "\\" + c)
    return out


def md_code(text: object) -> Markdown:
    """Text as a Markdown code span (fenced by more backticks than it holds in a row)."""
    one = re.sub(r"\s+", " ", str(text)).replace("|", "\\|")
    fence = "`" * (max(map(len, re.findall("`+", one)), default=0) + 1)
    pad = " " if one.startswith("`") or one.endswith("`") else ""
    return Markdown(f"{fence}{pad}{one}{pad}{fence}")


def md_url(path: str) -> str:
    """A relative POSIX path as a link destination (percent-encoded: no ``)``, space or ``<``)."""
    return quote(path, safe="/")


def _cell(text: str) -> str:
    return text if isinstance(text, Markdown) else md_text(text)


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    """A GitHub-flavoured Markdown table, as its lines."""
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
    """The summary as Markdown text (deterministic); the paper comparison only when
    ``report.reference`` is ``"paper"``."""
    out = [f"# hydrocli report: {md_text(report.experiment)}", ""]
    if report.description:
        out += [_paragraph(report.description), ""]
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
        out += _paper_comparison(report)
        out += _errata(report)
    else:
        out += table(
            ["stage", "what", "state", "why"],
            [[s.cli, s.title, _state(s), overview.why(s)] for s in report.sections],
        )
        out += _overview_checks(report)
    out += _provenance(report)
    for s in report.sections:
        out += _section(s)
    return "\n".join(out).rstrip() + "\n"


def _paper_comparison(report: Report) -> list[str]:
    out = [
        "## Paper comparison",
        "",
        "Every number the paper reports beside this run's; the paper's values are references only.",
        "",
    ]
    return out + table(
        ["stage", "quantity", "paper", "this run", "Δ", "verdict", "why they differ"],
        [_cmp(c, True) for c in report.comparisons],
    )


def _provenance(report: Report) -> list[str]:
    """The manifest, seed, version and environment, then each artefact's digests."""
    out = ["## Provenance", ""]
    out += table(
        ["", ""],
        [
            [
                "manifest",
                Markdown(md_code(report.manifest) + (" (built-in)" if report.builtin else "")),
            ],
            ["manifest sha256", md_code(report.manifest_digest)],
            ["seed", str(report.seed)],
            ["hydrocli version", report.version],
            ["environment", ", ".join(f"{k} {v}" for k, v in report.environment.items())],
        ],
    )
    return out + table(
        ["stage", "artefact", "sha256", "params hash", "inputs"],
        [
            [
                s.cli,
                md_code(s.artefact),
                md_code(s.digest[:16]),
                md_code(s.provenance.get("params_hash", "")),
                Markdown(
                    ", ".join(
                        f"{md_text(k)} {md_code(str(v)[:16])}"
                        for k, v in sorted((s.provenance.get("inputs") or {}).items())
                    )
                    or "—"
                ),
            ]
            for s in report.sections
            if s.ran
        ],
    )


def _overview_checks(report: Report) -> list[str]:
    """The verdict, every failed check, and the operating pressure's chain."""
    v = overview.verdict(report.sections)
    out = [f"**Verdict: {md_text(v.state)}** — {md_text(v.text)}", ""]
    found = overview.warnings(report.sections)
    if found:
        out += ["**Warnings: failed checks, by cause**", ""]
        for cause, meaning, group in overview.by_cause(found):
            out += [f"*{cause}* ({len(group)}): {meaning}", ""]
            out += table(
                ["stage", "check", "value", "threshold", "what it means"], [w.row() for w in group]
            )
    settings = overview.settings(report.sections)
    if settings:
        out += ["**Settings the numbers depend on**", ""]
        out += table(["stage", "what", "value"], settings)
    rows = overview.chain(report.sections)
    if rows:
        out += ["**Operating pressure through the study**", ""]
        out += table(["stage", "supply pressure", "relief setting", "from", "how"], rows)
    recorded = overview.stage_warnings(report.sections)
    if recorded:
        out += ["**Warnings the stages recorded** (results weakened, not stopped)", ""]
        out += table(["stage", "warning"], recorded)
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
    out = [f"## {md_text(s.title)} ({md_code(s.cli)}): {md_text(_state(s))}", ""]
    if s.paper_section:
        out += [f"Paper: {md_text(s.paper_section)}.", ""]
    if s.summary:
        out += [s.summary.replace("``", "`"), ""]  # hydrocli's own docstring text
    if not s.ran:
        return out + [f"Not run: {md_text(s.reason)}.", ""]
    if s.state != "up-to-date":
        out += [f"Stale: {md_text(s.reason)}; shown as last run.", ""]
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
        out += [f"![{md_text(s.cli)}: {md_text(name)}]({md_url(path)})", ""]
    return out


def _table(t: Table) -> list[str]:
    note = [_paragraph(t.note), ""] if t.note.strip() else []
    title = [f"**{md_text(t.title)}**", ""] if t.title.strip() else []
    return title + table(t.header, t.rows) + note


def _paragraph(text: str) -> str:
    """Free text as one Markdown paragraph (a leading block marker escaped)."""
    out = md_text(text).strip()
    return "\\" + out if re.match(r"[#>+\-=*]|\d+[.)]", out) else out
