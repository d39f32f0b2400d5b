"""The paper audit, claim by claim: each claim of :data:`hydrocli.paper.CLAIMS` checked.

A check reads this run's results (and the pressure sweep's per-force errors) and the paper's
own numbers, and returns what this run measured, a verdict and the reason:

``reproduced``
    this run shows what the paper states (within the tolerance the reason names);
``differs``
    this run shows something else;
``contradicted by the paper itself``
    the paper's own numbers disagree (computed here, not typed in);
``not testable here``
    a diagram, a definition, a setting this run takes as given, or a value it was built to
    match -- the reason says which.

This module is the engine (the evidence, the registry :data:`CHECKS`, :func:`evaluate` and
the writers); the checks themselves live in :mod:`hydrocli.report.claim_checks_design` and
:mod:`hydrocli.report.claim_checks_study`, imported at the end so that each registers
itself.  The internal-consistency computations (:func:`eq14_omega_m`, :func:`eq15_poles`,
...) live in :mod:`hydrocli.report.paper_maths`; they use only the paper's printed
numbers, and tests check each against a hand calculation.  Only
:mod:`hydrocli.report` imports this module, and only for a manifest with ``reference: paper``.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hydrocli import artefacts, paper
from hydrocli.errors import HydroError
from hydrocli.rows import fmt

__all__ = [
    "REPRODUCED",
    "DIFFERS",
    "SELF",
    "UNTESTABLE",
    "VERDICTS",
    "Absent",
    "ClaimRow",
    "Evidence",
    "CSV_NAME",
    "JSON_NAME",
    "CHECKS",
    "evaluate",
    "misprint_rows",
    "verdict_counts",
    "write",
    "to_csv",
    "to_json",
]

REPRODUCED = "reproduced"
DIFFERS = "differs"
SELF = "contradicted by the paper itself"
UNTESTABLE = "not testable here"
VERDICTS = (REPRODUCED, DIFFERS, SELF, UNTESTABLE)
DASH = "—"
MPa = 1e-6


# --------------------------------------------------------------------------- evidence
class Absent(Exception):
    """A check needs a stage result this run does not have."""


@dataclass
class Evidence:
    """What the checks read: each stage's results (None: not run), the sweep's per-force
    errors, and its artefact (whose provenance holds the bench, controller and grid a check
    may simulate further)."""

    results: dict[str, dict | None]
    sweep: dict[str, np.ndarray]
    sweep_path: Path | None = None

    def r(self, stage: str) -> dict:
        """The stage's results; :class:`Absent` when it has not run."""
        got = self.results.get(stage)
        if not got:
            raise Absent(f"the {stage.replace('_', '-')} stage has not run")
        return got

    def array(self, name: str) -> np.ndarray:
        """A pressure-sweep dataset (``pressures``, ``forces``, ``error/iae``,
        ``unreachable``); :class:`Absent` when the sweep's artefact is not available."""
        if name not in self.sweep:
            raise Absent("the pressure-sweep artefact is not available")
        return self.sweep[name]

    @classmethod
    def read(cls, output_dir: Path, sections: list[Any]) -> Evidence:
        """Gather the evidence from the report's sections (artefacts read once)."""

        results = {s.name: s.results for s in sections}
        sweep: dict[str, np.ndarray] = {}
        path = None
        for s in sections:
            if s.name == "pressure_sweep" and s.ran and s.artefact:
                try:
                    path = Path(output_dir) / s.artefact
                    art = artefacts.read(path, s.name)
                    for key in ("pressures", "forces", "error/iae", "unreachable"):
                        sweep[key] = np.asarray(art[key])
                except (HydroError, KeyError):
                    sweep, path = {}, None
        return cls(results, sweep, path)


@dataclass(frozen=True)
class ClaimRow:
    """One row of the claims table: the claim (key in :data:`hydrocli.paper.CLAIMS`, place,
    brief quote), what this run measured ("—" for a claim checked on the paper's numbers
    alone), the verdict (one of :data:`VERDICTS`) and why, with the numbers computed."""

    key: str
    where: str
    claim: str
    measured: str
    verdict: str
    reason: str

    def as_dict(self) -> dict[str, str]:
        """The row as a plain dict (for JSON)."""
        return asdict(self)


Outcome = tuple[str, str, str]  # measured, verdict, reason
CHECKS: dict[str, Callable[[Evidence], Outcome]] = {}


def _check(fn: Callable[[Evidence], Outcome]) -> Callable[[Evidence], Outcome]:
    CHECKS[fn.__name__.removeprefix("_check_")] = fn
    return fn


def evaluate(ev: Evidence) -> list[ClaimRow]:
    """Every claim of the paper, checked against this run, in the paper's order.

    A check whose stage has not run gives "not testable here" with the reason; a check that
    fails on odd results says so rather than failing the report.
    """
    rows = []
    for c in paper.CLAIMS:
        fn = CHECKS.get(c.check_name)
        if fn is None:
            out: Outcome = (DASH, UNTESTABLE, f"no check {c.check_name!r} (a bug)")
        else:
            try:
                out = fn(ev)
            except Absent as exc:
                out = (DASH, UNTESTABLE, str(exc))
            except (KeyError, IndexError, TypeError, ValueError, ZeroDivisionError) as exc:
                out = (DASH, UNTESTABLE, f"this run's results lack what the check needs ({exc})")
        rows.append(ClaimRow(c.key, c.where, c.quote, *out))
    return rows


def verdict_counts(rows: list[ClaimRow]) -> dict[str, int]:
    """How many rows carry each verdict (in :data:`VERDICTS` order, zeros left out)."""
    counts = {v: sum(1 for r in rows if r.verdict == v) for v in VERDICTS}
    return {v: n for v, n in counts.items() if n}


def misprint_rows() -> list[list[str]]:
    """The paper's misprints and slips as table rows: where, kind, printed, corrected, why."""

    def show(v: Any, unit: str) -> str:
        if v is None:
            return "unknown"
        if isinstance(v, tuple) and v and all(isinstance(x, tuple) for x in v):
            return " / ".join(f"({fmt(x, 1.0, '.4g')})" for x in v)  # num / den
        if unit == "Pa":
            return fmt(v, MPa, ".4g", "MPa")
        return fmt(v, 1.0, ".4g", unit)

    return [
        [m.where, m.kind, show(m.printed, m.unit), show(m.corrected, m.unit), m.reason]
        for m in paper.MISPRINTS.values()
    ]


#: The claims table's files, written beside the report.
CSV_NAME = "claims.csv"
JSON_NAME = "claims.json"


def write(folder: Path, rows: list[ClaimRow]) -> tuple[Path, Path]:
    """Write ``claims.csv`` and ``claims.json`` into ``folder`` (atomically, reproducibly)."""

    paths = (Path(folder) / CSV_NAME, Path(folder) / JSON_NAME)
    artefacts.write_text(paths[0], to_csv(rows))
    artefacts.write_text(paths[1], to_json(rows))
    return paths


_FIELDS = ("key", "where", "claim", "measured", "verdict", "reason")


def to_csv(rows: list[ClaimRow]) -> str:
    """The claims table as CSV (header row, one row per claim; ``\\n`` line ends)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(_FIELDS)
    for r in rows:
        w.writerow([getattr(r, f) for f in _FIELDS])
    return buf.getvalue()


def to_json(rows: list[ClaimRow]) -> str:
    """The claims table as JSON (a list of objects; stable key order and spacing)."""
    return json.dumps([r.as_dict() for r in rows], indent=1, ensure_ascii=False) + "\n"


# --------------------------------------------------------------------------- helpers
def _mpa(p: float) -> str:
    return f"{p * MPa:.3f} MPa"


def _within(ours: float, theirs: float, tol: float) -> str:
    return REPRODUCED if abs(ours - theirs) <= tol * abs(theirs) else DIFFERS


def _pct(ours: float, theirs: float) -> str:
    return f"{100 * (ours - theirs) / theirs:+.0f} %"


def _check_by_name(results: dict, name: str) -> dict:
    for c in results.get("checks") or []:
        if c.get("name") == name:
            return c
    raise KeyError(name)


def _conv(r: dict) -> str:
    return str(r["initial"])


def _sweep_iae(ev: Evidence) -> tuple[np.ndarray, np.ndarray]:
    r = ev.r("pressure_sweep")
    p = np.asarray(ev.array("pressures"), float)
    return p, np.asarray(r["summed_error"]["iae"], float)


def _variation(y: np.ndarray) -> float:
    """(max - min) / max of a column: how much the pressure changes it."""
    return float((np.max(y) - np.min(y)) / np.max(y)) if np.max(y) > 0 else 0.0


# the checks, by area; imported last so that each registers itself in CHECKS (they import
# this module's engine)
from hydrocli.report import claim_checks_design, claim_checks_study  # noqa: E402, F401
