"""What the report shows for each stage: a small, data-driven mapping.

Each stage contributes a :class:`StageSpec`: key-result rows (a dotted path into the
artefact's ``results`` -> label, unit, scale), paper-comparison rows (our key beside a number
of :mod:`hydrocli.paper`, shown only for a manifest with ``reference: paper``) and optional
extra tables.  Result keys have one spelling each (docs/artefacts.md); a key a stage did not
write (e.g. a stage that stopped early) shows as "—".

The paper's numbers are for display beside ours only; nothing computes with them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from hydrocli import paper

__all__ = ["lookup", "fmt", "Row", "PaperRow", "Table", "StageSpec", "PaperComparison", "compare"]

MISSING = object()
DASH = "—"

Keys = str | Sequence[str] | Callable[[dict], Any]


def lookup(results: dict | None, keys: Keys | None) -> Any:
    """The value at the dotted key ``keys`` (``"fits.2.pressure"``), or :data:`MISSING`.

    Parameters
    ----------
    results : dict or None
        A stage's results.
    keys : str, sequence of str, callable or None
        A dotted path (a sequence: the first path present wins), or a callable of the results
        (for derived values; an exception inside it -- a key it needs is absent -- gives
        :data:`MISSING`).

    Returns
    -------
    Any
        The value, or :data:`MISSING`.
    """
    if results is None or keys is None:
        return MISSING
    if callable(keys):
        try:
            value = keys(results)
        except Exception:  # a derived value whose inputs are absent or odd: not reported
            return MISSING
        return MISSING if value is None else value
    for key in [keys] if isinstance(keys, str) else keys:
        value = _path(results, key.split("."))
        if value is not MISSING and value is not None:
            return value
    return MISSING


def _path(obj: Any, parts: list[str]) -> Any:
    for part in parts:
        if isinstance(obj, dict) and part in obj:
            obj = obj[part]
        elif isinstance(obj, list) and _index_ok(part, len(obj)):
            obj = obj[int(part)]
        else:
            return MISSING
    return obj


def _index_ok(part: str, n: int) -> bool:
    return part.lstrip("-").isdigit() and -n <= int(part) < n


def fmt(value: Any, scale: float = 1.0, spec: str = ".4g", unit: str = "") -> str:
    """A value for display: numbers scaled and formatted, lists joined, absent -> "—".

    Parameters
    ----------
    value : object
        The value (SI).
    scale : float, optional
        Multiplier for display (e.g. 1e-6 for MPa).
    spec : str, optional
        Format spec of numbers.
    unit : str, optional
        Appended after numbers.

    Returns
    -------
    str
    """
    if value is MISSING or value is None:
        return DASH
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int | float):
        if isinstance(value, float) and not math.isfinite(value):
            return "not finite" if not math.isnan(value) else "n/a"
        scaled = value * scale if scale != 1.0 else value
        try:
            text = format(scaled, spec)
        except ValueError:  # e.g. an integer format for a float
            text = format(scaled, ".4g")
        return f"{text} {unit}".strip()
    if isinstance(value, list | tuple):
        if not value:
            return "none"
        if len(value) > 8:
            return f"{len(value)} values"
        return ", ".join(fmt(v, scale, spec) for v in value) + (f" {unit}" if unit else "")
    if isinstance(value, dict):
        return f"{len(value)} entries"
    return str(value)


@dataclass(frozen=True)
class Row:
    """One key result: ``key`` (dotted path(s) or callable) shown as ``value*scale unit``.

    Parameters
    ----------
    key : str or tuple of str or callable
        Where the value is in the results.
    label : str
        Row label.
    unit : str, optional
        Display unit.
    scale : float, optional
        Multiplier from SI to the display unit.
    spec : str, optional
        Number format.
    """

    key: Keys
    label: str
    unit: str = ""
    scale: float = 1.0
    spec: str = ".4g"


@dataclass(frozen=True)
class PaperRow:
    """One number the paper reports, beside ours.

    ``ours``: where our value is; ``ref``: the key of the paper's value in
    :data:`hydrocli.paper.REFERENCES` (``index`` picks one element of a tuple value).
    ``unit``/``scale``/``spec`` display both values.  ``tol`` is the relative difference still
    called agreement; ``comparable=False`` marks numbers in units or conventions that differ
    (then no agreement is claimed).  ``note`` says why they differ (a string, or a callable of
    the results).

    Parameters
    ----------
    label : str
        Row label.
    ours : str or tuple of str or callable or None
        Where our value is in the results.
    ref : str
        Key of the paper's value.
    index : int, optional
        Element of a tuple value.
    unit, scale, spec : optional
        Display unit, multiplier from SI, number format.
    tol : float, optional
        Relative difference still called agreement [-].
    comparable : bool, optional
        False for numbers in different units or conventions.
    note : str or callable, optional
        Why they differ.
    missing : str or callable, optional
        Shown when our results lack the value.
    """

    label: str
    ours: Keys | None
    ref: str
    index: int | None = None
    unit: str = ""
    scale: float = 1.0
    spec: str = ".4g"
    tol: float = 0.05
    comparable: bool = True
    note: str | Callable[[dict], str] = ""
    missing: str | Callable[[dict], str] = "this stage's results have no such value"

    @property
    def printed(self) -> Any:
        """The paper's value (SI), from :mod:`hydrocli.paper`."""
        v = paper.value(self.ref)
        return v[self.index] if self.index is not None else v


@dataclass
class Table:
    """A plain table for both renderers.

    Parameters
    ----------
    title : str
        Table title.
    header : list of str
        Column headings.
    rows : list of list of str
        Cells.
    note : str, optional
        Shown under the table.
    """

    title: str
    header: list[str]
    rows: list[list[str]]
    note: str = ""


@dataclass(frozen=True)
class StageSpec:
    """What the report shows for one stage.

    Parameters
    ----------
    name, title : str
        Stage name and heading.
    rows : tuple of Row, optional
        Key results.
    paper : tuple of PaperRow, optional
        Numbers compared with the paper.
    tables : tuple of callable, optional
        ``make(results) -> Table or None``.
    paper_tables : tuple of callable, optional
        Tables shown only with the paper comparison.
    """

    name: str
    title: str
    rows: tuple[Row, ...] = ()
    paper: tuple[PaperRow, ...] = ()
    tables: tuple[Callable[[dict], Table | None], ...] = field(default=())
    paper_tables: tuple[Callable[[dict], Table | None], ...] = field(default=())

    @property
    def paper_section(self) -> str:
        """Where the paper treats this step of the study ("" if it does not)."""
        return paper.STAGE_SECTIONS.get(self.name, "")


# --------------------------------------------------------------------------- comparison
@dataclass
class PaperComparison:
    """One paper number beside ours, as shown.

    Parameters
    ----------
    stage, label : str
        Stage and row label.
    paper, ours, delta : str
        Formatted paper value, our value and their relative difference.
    verdict : str
        ``agrees``, ``differs``, ``not comparable``, ``not run`` or ``not reported``.
    note : str
        Why.
    """

    stage: str
    label: str
    paper: str
    ours: str
    delta: str
    verdict: str  # agrees | differs | not comparable | not run | not reported
    note: str


def compare(stage: str, row: PaperRow, results: dict | None, ran: bool) -> PaperComparison:
    """Our value beside the paper's, the relative difference and a short reason.

    Parameters
    ----------
    stage : str
        The stage's name.
    row : PaperRow
        What to compare.
    results : dict or None
        The stage's results.
    ran : bool
        Whether the stage has results to show.

    Returns
    -------
    PaperComparison
    """
    paper_value = row.printed
    ours = lookup(results, row.ours) if ran else MISSING
    paper_txt = fmt(paper_value, row.scale, row.spec, row.unit)
    if not ran:
        return PaperComparison(stage, row.label, paper_txt, DASH, DASH, "not run", "")
    if ours is MISSING:
        return PaperComparison(
            stage,
            row.label,
            paper_txt,
            DASH,
            DASH,
            "not reported",
            _note(row, results, row.missing),
        )
    if isinstance(ours, float) and not math.isfinite(ours):
        text = "not settled" if "settl" in row.label.lower() else fmt(ours)
        return PaperComparison(
            stage, row.label, paper_txt, text, DASH, "differs", _note(row, results)
        )
    delta, verdict = _delta(ours, paper_value, row)
    note = _note(row, results) if verdict != "agrees" else ""
    return PaperComparison(
        stage, row.label, paper_txt, fmt(ours, row.scale, row.spec, row.unit), delta, verdict, note
    )


def _note(row: PaperRow, results: dict | None, note: Any = None) -> str:
    note = row.note if note is None else note
    try:
        return note(results or {}) if callable(note) else note
    except Exception:  # a note built from absent results: leave it out
        return "" if note is row.note else "this stage's results have no such value"


def _delta(ours: Any, paper: Any, row: PaperRow) -> tuple[str, str]:
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in (ours, paper))
    if numeric:
        if not (math.isfinite(ours) and math.isfinite(paper)):
            return DASH, "differs"
        rel = (ours - paper) / abs(paper) if paper else math.inf
        if not row.comparable:
            return DASH, "not comparable"
        if row.unit == "%":  # a percentage: its difference in points, not relative
            return f"{ours - paper:+.1f} points", "agrees" if abs(rel) <= row.tol else "differs"
        text = (
            f"{100 * rel:+.0f} %"
            if math.isfinite(rel) and abs(rel) < 1e3
            else f"x {ours / paper:.3g}"
            if paper
            else DASH
        )
        return text, "agrees" if abs(rel) <= row.tol else "differs"
    if isinstance(ours, list | tuple) and isinstance(paper, list | tuple):
        same = list(map(str, ours)) == list(map(str, paper))
        same_set = set(map(str, ours)) == set(map(str, paper))
        if not row.comparable:
            return DASH, "not comparable"
        return (
            "same" if same else "same set" if same_set else "different"
        ), "agrees" if same_set else "differs"
    if not row.comparable:
        return DASH, "not comparable"
    return DASH, "agrees" if str(ours) == str(paper) else "differs"
