"""The report (``report.html`` + ``report.md``) and the generated documentation.

:func:`build` collects every stage's results, figures and provenance (stages that have not run
are shown as such) and writes one self-contained HTML page (figures embedded, no network
needed) and a Markdown summary into the output folder.  What each stage contributes is the
data-driven mapping in :mod:`hydrocli.report.sections`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hydrocli import artefacts
from hydrocli.manifest import Manifest

HTML_NAME = "report.html"
MD_NAME = "report.md"


@dataclass(frozen=True)
class Built:
    """Where the report went, and a one-line count of what it shows."""

    html: Path
    markdown: Path
    stages_run: list[str]
    stages_not_run: list[str]
    comparisons: dict[str, int]

    def as_dict(self) -> dict:
        return {
            "html": str(self.html),
            "markdown": str(self.markdown),
            "stages_run": self.stages_run,
            "stages_not_run": self.stages_not_run,
            "comparisons": self.comparisons,
        }


def build(manifest: Manifest) -> Built:
    """Write ``report.html`` and ``report.md`` into the manifest's output folder.

    Parameters
    ----------
    manifest : Manifest

    Returns
    -------
    Built
        The two paths and a summary of what the report contains.
    """
    from hydrocli.report import html, markdown
    from hydrocli.report.collect import collect

    out = manifest.output_dir
    with artefacts.OutputLock(out):
        report = collect(manifest)
        artefacts.write_text(out / HTML_NAME, html.render(report))
        artefacts.write_text(out / MD_NAME, markdown.render(report))
    counts: dict[str, int] = {}
    for c in report.comparisons:
        counts[c.verdict] = counts.get(c.verdict, 0) + 1
    return Built(
        out / HTML_NAME,
        out / MD_NAME,
        [s.name for s in report.sections if s.ran],
        [s.name for s in report.sections if not s.ran],
        counts,
    )
