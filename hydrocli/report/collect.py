"""Gather what the report shows: stage states, results, figures and provenance.

Pure reading: artefacts through :mod:`hydrocli.artefacts`, nothing written here.  A stage whose
artefact is absent (or unreadable) becomes a "not run" section; the report never fails because
one stage is missing or has changed its results.
"""

from __future__ import annotations

import platform
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydrocli import __version__, artefacts, paper, runner, sourcecode, stages, staleness
from hydrocli.artefacts import figures as figure_files
from hydrocli.errors import ArtefactError
from hydrocli.manifest import Manifest
from hydrocli.report import claims
from hydrocli.report.paper_rows import PAPER, PaperComparison, PaperSection, compare
from hydrocli.rows import MISSING, StageReport, Table, fmt, lookup
from hydrocli.stages.plotting import ZOOMABLE
from hydrocli.stages.registry import STAGES

__all__ = [
    "StageSection",
    "Report",
    "collect",
    "environment",
    "flatten",
    "paper_claims",
    "show",
]

NOT_IN_MANIFEST = "not in manifest"


@dataclass
class StageSection:
    """Everything the report shows for one stage: its state, results, provenance, the rows
    and tables of its declaration, the paper comparisons, its figures (PNG bytes; SVG for the
    zoomable ones) and every scalar result (:func:`flatten`), and what went wrong reading it."""

    name: str
    title: str
    paper_section: str  # "" unless the manifest asks for the paper comparison
    summary: str
    state: str
    reason: str
    artefact: str = ""
    digest: str = ""
    provenance: dict[str, Any] = field(default_factory=dict)
    results: dict[str, Any] | None = None
    rows: list[tuple[str, str]] = field(default_factory=list)  # (label, value with unit)
    tables: list[Table] = field(default_factory=list)
    comparisons: list[PaperComparison] = field(default_factory=list)
    figures: dict[str, bytes] = field(default_factory=dict)
    figure_files: dict[str, str] = field(default_factory=dict)  # relative to the output folder
    zoomable: dict[str, bytes] = field(default_factory=dict)  # SVG bytes
    all_results: list[tuple[str, str]] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def ran(self) -> bool:
        """Whether the stage has results to show."""
        return self.results is not None

    @property
    def cli(self) -> str:
        """The stage's CLI command name (``pressure-sweep``)."""
        return stages.cli_name(self.name)


@dataclass
class Report:
    """The report's content, for both renderers: the manifest's identity, one section per
    stage in pipeline order, and the paper audit's rows (only with ``reference: paper``)."""

    experiment: str
    description: str
    manifest: str
    manifest_digest: str
    builtin: bool
    seed: int
    version: str
    output_dir: Path
    sections: list[StageSection]
    manifest_text: str = ""
    environment: dict[str, str] = field(default_factory=dict)
    reference: str | None = None  # the manifest's ``reference`` (``"paper"``) or None
    claims: list[Any] = field(default_factory=list)  # claims.ClaimRow, with the paper only

    @property
    def comparisons(self) -> list[PaperComparison]:
        """Every paper comparison of every section, in order."""
        return [c for s in self.sections for c in s.comparisons]


def collect(manifest: Manifest) -> Report:
    """Read every stage's artefact (where present) and assemble the report's content."""
    states = {s.stage: s for s in staleness.status(manifest)}
    names = list(stages.ORDER) + [n for n in manifest.stages if n not in stages.ORDER]
    sections = [_section(manifest, name, states.get(name)) for name in names]
    return Report(
        experiment=manifest.experiment,
        description=manifest.model.description.strip(),
        manifest=str(manifest.path),
        manifest_digest=artefacts.digest(manifest.path),
        builtin=manifest.builtin,
        seed=manifest.seed,
        version=__version__,
        output_dir=manifest.output_dir,
        sections=sections,
        manifest_text=artefacts.read_text(manifest.path) or "",
        environment=environment(),
        reference=manifest.model.reference,
        claims=paper_claims(manifest, sections),
    )


def paper_claims(manifest: Manifest, sections: list[StageSection]) -> list[Any]:
    """The paper audit's rows (:mod:`hydrocli.report.claims`); none without ``reference:
    paper``."""
    if manifest.model.reference != "paper":
        return []
    return claims.evaluate(claims.Evidence.read(manifest.output_dir, sections))


def environment() -> dict[str, str]:
    """Versions of Python and the numerical libraries (results can depend on them)."""
    return {"python": platform.python_version(), **sourcecode.library_versions()}


def _section(manifest: Manifest, name: str, st: staleness.StageStatus | None) -> StageSection:
    stage = STAGES.get(name)
    shown = stage.report if stage else StageReport(name.replace("_", " ").capitalize())
    with_paper = manifest.model.reference == "paper"
    section = paper.STAGE_SECTIONS.get(name, "") if with_paper else ""
    if st is None:
        sec = StageSection(
            name,
            shown.title,
            section,
            _summary(name),
            NOT_IN_MANIFEST,
            "the manifest has no such stage",
        )
    else:
        sec = StageSection(
            name,
            shown.title,
            section,
            _summary(name),
            st.state,
            st.reason,
            artefact=_rel(st.artefact, manifest.output_dir),
        )
        if st.state in (staleness.UP_TO_DATE, staleness.STALE):
            _fill(sec, manifest, st.artefact)
    show(sec, shown, PAPER.get(name, PaperSection()) if with_paper else PaperSection())
    return sec


def show(sec: StageSection, shown: StageReport, beside: PaperSection) -> None:
    """Fill ``sec``'s rows, tables and paper comparisons from its results: the stage's own
    (``shown``, its :attr:`~hydrocli.stages.base.Stage.report`) and the paper's (``beside``)."""
    sec.comparisons = [compare(sec.name, row, sec.results, sec.ran) for row in beside.rows]
    if not sec.ran:
        return
    r = sec.results or {}
    sec.rows = [
        (row.label, fmt(lookup(r, row.key), row.scale, row.spec, row.unit)) for row in shown.rows
    ]
    for make in beside.tables + shown.tables:
        try:
            table = make(r)
        except Exception as exc:  # a changed result layout must not break the report
            sec.problems.append(
                f"table {getattr(make, '__name__', '?')}: {type(exc).__name__}: {exc}"
            )
            continue
        if table is not None and table.title not in {t.title for t in sec.tables}:
            sec.tables.append(table)
    sec.all_results = flatten(r)


def _fill(sec: StageSection, manifest: Manifest, path: Path) -> None:
    try:
        artefacts.check_inside(path, manifest.output_dir, "artefact")
        art = artefacts.read(path, sec.name)
    except ArtefactError as exc:
        sec.state, sec.reason = staleness.INVALID, exc.message
        return
    sec.results = art.results
    sec.provenance = art.provenance
    sec.digest = artefacts.digest(path)
    folder = runner.figure_dir(manifest, sec.name)
    sec.figures = artefacts.read_pngs(folder, manifest.output_dir)
    sec.figure_files = {n: _rel(folder / f"{n}.png", manifest.output_dir) for n in sec.figures}
    if not sec.figures:
        sec.figures = _render_figures(sec, art)
    sec.zoomable = _zoomable(sec, art, folder, manifest.output_dir)


def _zoomable(
    sec: StageSection, art: artefacts.Artefact, folder: Path, root: Path
) -> dict[str, bytes]:
    """SVGs of the stage's zoomable figures: the figure folder's (the runner writes them), or
    drawn now from the artefact (a copied artefact, a folder from an older hydrocli)."""
    names = [n for n in sec.figures if n in ZOOMABLE.get(sec.name, ())]
    svgs = artefacts.read_pngs(folder, root, ".svg")
    out = {n: svgs[n] for n in names if n in svgs}
    todo = [n for n in names if n not in out]
    if not todo:
        return out
    try:
        figs = STAGES[sec.name].figures(art)
    except Exception as exc:
        sec.problems.append(f"zoomable figures: {type(exc).__name__}: {exc}")
        return out
    for n in todo:
        if n in figs:
            out[n] = figure_files.figure_bytes(figs[n], "svg", salt=f"{sec.name}-{n}")
    return {n: out[n] for n in names if n in out}


def _render_figures(sec: StageSection, art: artefacts.Artefact) -> dict[str, bytes]:
    """Figures made in memory when the figure files are absent (e.g. a copied artefact)."""
    try:
        figs = STAGES[sec.name].figures(art)
    except Exception as exc:
        sec.problems.append(f"figures: {type(exc).__name__}: {exc}")
        return {}
    out = {}
    for name, fig in sorted(figs.items()):
        out[name] = figure_files.figure_bytes(fig, "png")
    return out


def _summary(name: str) -> str:
    doc = stages.doc(name)
    first = doc.strip().split("\n\n")[0]
    return " ".join(first.split())


def _rel(path: Path, base: Path) -> str:
    try:
        return str(Path(path).relative_to(base))
    except ValueError:
        return str(path)


def flatten(obj: Any, prefix: str = "", depth: int = 0, limit: int = 300) -> list[tuple[str, str]]:
    """Every scalar in the results as (dotted key, text), for the "all results" listing:
    dicts and lists of dicts walked 4 levels deep, at most ``limit`` entries."""
    out: list[tuple[str, str]] = []
    if isinstance(obj, dict) and depth < 4:
        for k, v in obj.items():
            out += flatten(v, f"{prefix}.{k}" if prefix else str(k), depth + 1, limit)
            if len(out) >= limit:
                return out[:limit]
    elif isinstance(obj, list) and obj and all(isinstance(v, dict) for v in obj) and depth < 4:
        for i, v in enumerate(obj[:20]):
            out += flatten(v, f"{prefix}.{i}", depth + 1, limit)
    else:
        out.append((prefix, fmt(obj if obj is not None else MISSING)))
    return out
