"""The paper's numbers beside ours: what a comparison row is, and the verdict it gets.

A :class:`PaperRow` names where our value is in a stage's ``results`` and the key of the
paper's value in :mod:`hydrocli.paper`; :func:`compare` formats both and says whether they
agree.  The paper's numbers are for display beside ours only; nothing computes with them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from hydrocli import paper
from hydrocli.rows import DASH, MISSING, Keys, TableMaker, fmt, lookup

__all__ = ["PaperRow", "PaperSection", "PaperComparison", "compare"]


@dataclass(frozen=True)
class PaperRow:
    """One number the paper reports, beside ours.

    ``ours``: where our value is (as :class:`hydrocli.rows.Row`'s ``key``); ``ref``: the key
    of the paper's value in :data:`hydrocli.paper.REFERENCES` (``index`` picks one element of
    a tuple value); ``unit``/``scale``/``spec`` display both values.  ``tol`` is the relative
    difference still called agreement; ``comparable=False`` marks numbers in units or
    conventions that differ (then no agreement is claimed).  ``note`` says why they differ and
    ``missing`` why ours is absent (a string, or a callable of the results).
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


@dataclass(frozen=True)
class PaperSection:
    """The paper's side of a stage's section: comparison rows, and tables shown before the
    stage's own (one with the same title replaces the stage's)."""

    rows: tuple[PaperRow, ...] = ()
    tables: tuple[TableMaker, ...] = ()


# --------------------------------------------------------------------------- comparison
@dataclass
class PaperComparison:
    """One paper number beside ours, as shown: formatted values, their relative difference,
    the verdict and why."""

    stage: str
    label: str
    paper: str
    ours: str
    delta: str
    verdict: str  # agrees | differs | not comparable | not run | not reported
    note: str


def compare(stage: str, row: PaperRow, results: dict | None, ran: bool) -> PaperComparison:
    """Our value beside the paper's, the relative difference and a short reason."""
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
