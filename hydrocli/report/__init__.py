"""The report (``report.html`` + ``report.md``) and the generated documentation.

:func:`build` collects every stage's results, figures and provenance (stages that have not run
are shown as such) and writes one self-contained HTML page (figures embedded, no network
needed) and a Markdown summary into the output folder.  A stage's section is what its
:class:`~hydrocli.stages.base.Stage` declares (``report``), with the paper's numbers
(:mod:`hydrocli.report.paper_rows`) beside them for a manifest with ``reference: paper``.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

from hydrocli import __version__, artefacts, sourcecode
from hydrocli.manifest import Manifest
from hydrocli.report import claims, collect, html, markdown
from hydrocli.stages.registry import STAGES

__all__ = ["Built", "build", "inputs_digest"]

HTML_NAME = "report.html"
MD_NAME = "report.md"


@dataclass(frozen=True)
class Built:
    """Where the report went, and a count of what it shows: the stages with and without
    results, the paper comparisons per verdict, and whether it was rebuilt (False: it was up
    to date and left alone)."""

    html: Path
    markdown: Path
    stages_run: list[str]
    stages_not_run: list[str]
    comparisons: dict[str, int]
    rebuilt: bool = True

    def as_dict(self) -> dict:
        """JSON-able form (paths as strings; ``rebuilt`` left out)."""
        return {
            "html": str(self.html),
            "markdown": str(self.markdown),
            "stages_run": self.stages_run,
            "stages_not_run": self.stages_not_run,
            "comparisons": self.comparisons,
        }


def build(manifest: Manifest, force: bool = False, to: Path | None = None) -> Built:
    """Write ``report.html`` and ``report.md`` into the manifest's output folder (or ``to``).

    Both files carry a digest of what they were made from (:func:`inputs_digest`); when it
    has not changed the files are left alone (not even their times change).  Checking that
    needs no lock, so an up-to-date report of a read-only archive is a no-op; the output
    folder is locked only to write into it.  Written to another folder (``to``), the report
    takes no lock on the output folder at all and its Markdown links the figures where they
    are (the report of an archive one cannot write).  ``force`` rewrites it even when its
    inputs have not changed.
    """
    out = manifest.output_dir
    dest = out if to is None else Path(to)
    digest = inputs_digest(manifest)
    kept = None if force else _kept(manifest, dest, digest)
    if kept is not None:  # reading needs no lock
        return kept
    if dest.resolve() != out.resolve():
        dest.mkdir(parents=True, exist_ok=True)
        return _write(manifest, dest, digest)
    with artefacts.OutputLock(out):
        digest = inputs_digest(manifest)  # again: another run may have changed the folder
        kept = None if force else _kept(manifest, dest, digest)
        return kept or _write(manifest, dest, digest)


def _kept(manifest: Manifest, dest: Path, digest: str) -> Built | None:
    """The report in ``dest`` when it carries ``digest`` (and the audit files are there)."""
    kept = _unchanged(dest, digest)
    return None if kept is None or _claims_missing(manifest, dest) else kept


def _write(manifest: Manifest, dest: Path, digest: str) -> Built:
    with artefacts.read_once():  # states, sections and the paper audit read each one once
        report = collect.collect(manifest)
    if dest.resolve() != manifest.output_dir.resolve():  # figures stay where they are
        for sec in report.sections:
            sec.figure_files = {
                n: Path(os.path.relpath(manifest.output_dir / f, dest)).as_posix()
                for n, f in sec.figure_files.items()
            }
    if report.claims:  # beside the report, before it: a stamped report implies them
        claims.write(dest, report.claims)
    counts: dict[str, int] = {}
    for c in report.comparisons:
        counts[c.verdict] = counts.get(c.verdict, 0) + 1
    built = Built(
        dest / HTML_NAME,
        dest / MD_NAME,
        [s.name for s in report.sections if s.ran],
        [s.name for s in report.sections if not s.ran],
        counts,
    )
    stamp = _stamp(digest, built)
    page = html.render(report)
    page = page.replace("</body>", stamp + "\n</body>", 1) if "</body>" in page else page + stamp
    artefacts.write_text(dest / HTML_NAME, page)
    artefacts.write_text(
        dest / MD_NAME, markdown.render(report).rstrip("\n") + "\n\n" + stamp + "\n"
    )
    return built


# --------------------------------------------------------------------------- rebuild check
_STAMP = re.compile(r"<!-- hydrocli report inputs (\{.*?\}) -->")
#: Files of the output folder the report does not show (or writes itself).
_NOT_SHOWN = {HTML_NAME, MD_NAME, "run-record.json", "claims.csv", "claims.json"}


def _claims_missing(manifest: Manifest, out: Path) -> bool:
    """True when the paper audit's files should be beside the report in ``out`` but are not."""
    wanted = manifest.model.reference == "paper"
    return wanted and not all((out / n).is_file() for n in ("claims.csv", "claims.json"))


def inputs_digest(manifest: Manifest) -> str:
    """SHA-256 of everything the report is made from.

    The manifest (path, bytes and resolved settings), every file of the output folder but
    the report itself, the run record and hidden files (artefacts, figures, summaries; by
    content; the stages' states follow from these), hydrocli's version and environment, and
    the source of the report and the stages and everything they import
    (:func:`hydrocli.sourcecode.source_digest`).  Like a stage's up-to-date check: same
    digest, same report.
    """
    h = hashlib.sha256(b"hydrocli-report-1\0")

    def add(*parts: object) -> None:
        for p in parts:
            h.update(str(p).encode() + b"\0")

    add(__version__, json.dumps(collect.environment(), sort_keys=True), manifest.path)
    add(artefacts.digest(manifest.path) if manifest.path.is_file() else "-")
    add(manifest.output_dir, artefacts.canonical_json(manifest.model.model_dump(mode="json")))
    for name, cfg in manifest.stages.items():
        add(name, artefacts.canonical_json(cfg.model_dump(mode="json")))
    out = manifest.output_dir
    for f in artefacts.walk(out):
        rel = f.relative_to(out)
        if f.is_file() and rel.as_posix() not in _NOT_SHOWN and not rel.name.startswith("."):
            add(rel.as_posix(), artefacts.digest(artefacts.check_inside(f, out, "file")))
    # the report's own code and every stage module (their figures, summaries and report
    # sections), with all they import: the same source digest a stage's up-to-date check uses
    add(sourcecode.source_digest([__name__, *(s.module for s in STAGES.values())]))
    return h.hexdigest()


def _stamp(digest: str, built: Built) -> str:
    info = {k: v for k, v in built.as_dict().items() if k not in ("html", "markdown", "rebuilt")}
    return f"<!-- hydrocli report inputs {json.dumps({'digest': digest, **info})} -->"


def _unchanged(out: Path, digest: str) -> Built | None:
    """The report as it is, when both files carry the stamp of these inputs."""
    stamps = []
    for name in (HTML_NAME, MD_NAME):
        text = artefacts.read_text(out / name) if (out / name).is_file() else None
        m = _STAMP.search(text or "")
        if m is None:
            return None
        stamps.append(m.group(1))
    try:
        info = json.loads(stamps[1])
    except ValueError:
        return None
    if stamps[0] != stamps[1] or info.get("digest") != digest:
        return None
    return Built(
        out / HTML_NAME,
        out / MD_NAME,
        list(info.get("stages_run", [])),
        list(info.get("stages_not_run", [])),
        dict(info.get("comparisons", {})),
        rebuilt=False,
    )
