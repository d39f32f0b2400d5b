"""What a stage shows in the report: its key-result rows, its tables, and how values read.

A stage declares a :class:`StageReport` (heading, :class:`Row` s, table factories) on its
:class:`~hydrocli.stages.base.Stage`; the report renders it.  A row or table names where its
value is in the stage's ``results`` (a dotted path, one spelling per quantity as in
docs/artefacts.md), so a key the stage did not write (a stage that stopped early) shows as
"—" instead of breaking the report.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = [
    "MISSING",
    "DASH",
    "Keys",
    "TableMaker",
    "MPa",
    "LPM",
    "METRIC_UNITS",
    "lookup",
    "fmt",
    "Row",
    "Table",
    "StageReport",
    "nested_table",
    "rows_table",
    "header",
    "cell",
]

MISSING = object()
DASH = "—"
#: Display scales from SI: Pa -> MPa, m³/s -> L/min.
MPa = 1e-6
LPM = 6e4

Keys = str | Sequence[str] | Callable[[dict], Any]


def lookup(results: dict | None, keys: Keys | None) -> Any:
    """The value at the dotted key ``keys`` (``"fits.2.pressure"``), or :data:`MISSING`.

    ``keys`` may be a sequence of paths (the first present wins) or a callable of the results
    for a derived value; an exception inside it (a key it needs is absent) gives MISSING.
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
    """A value (SI) for display: numbers times ``scale`` in ``spec`` with ``unit``, lists
    joined, absent -> "—"."""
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
    """One key result: the value at ``key`` (dotted path(s) or a callable of the results),
    shown as ``value * scale`` in number format ``spec`` with the display ``unit``."""

    key: Keys
    label: str
    unit: str = ""
    scale: float = 1.0
    spec: str = ".4g"


@dataclass
class Table:
    """A plain table for both renderers: title, column headings, cells and a note below."""

    title: str
    header: list[str]
    rows: list[list[str]]
    note: str = ""


#: ``make(results) -> Table or None`` (None: the results have nothing to tabulate).
TableMaker = Callable[[dict], Table | None]


@dataclass(frozen=True)
class StageReport:
    """A stage's section of the report: its heading, key-result rows and table factories."""

    title: str
    rows: tuple[Row, ...] = ()
    tables: tuple[TableMaker, ...] = ()


# --------------------------------------------------------------------------- table factories
def nested_table(
    key: str, title: str, columns: tuple[tuple[str, str, float, str], ...] = (), note: str = ""
) -> TableMaker:
    """A table of the results' dict of dicts at ``key``, a row per outer key.

    ``columns``: (inner dotted key, heading, scale, format); by default every scalar inner key.
    """

    def make(r: dict) -> Table | None:
        data = lookup(r, key)
        if not isinstance(data, dict) or not data:
            return None
        if isinstance(next(iter(data.values())), list):  # list-of-rows form
            return None
        cols = columns or tuple((k, k, 1.0, ".4g") for k in _scalar_keys(data))
        rows = [[str(name)] + [_nested_cell(v, c) for c in cols] for name, v in data.items()]
        return Table(title, [""] + [c[1] for c in cols], rows, note)

    return make


def _nested_cell(v: Any, col: tuple[str, str, float, str]) -> str:
    value = lookup(v, col[0]) if isinstance(v, dict) else MISSING
    if col[0].startswith("paper") and (value is None or value is MISSING):
        return "— (not in the paper)"
    if "settl" in col[0] and (value is None or isinstance(value, float) and value != value):
        return "not settled"
    return fmt(value, col[2], col[3])


def _scalar_keys(data: dict) -> list[str]:
    keys: list[str] = []
    for v in data.values():
        if isinstance(v, dict):
            keys += [
                k for k, x in v.items() if isinstance(x, int | float | str | bool) and k not in keys
            ]
    return keys[:10]


_FIRST = ("scenario", "controller", "segment", "quantity", "paper", "ours")
_LAST = ("explanation", "note")
#: Units of the step-metric columns (control.metrics; the bench's force in N, the model's
#: sensor output in V): a header reads "settling time 2 % [s]".
METRIC_UNITS = {
    "settling_time_2": "s",
    "settling_time_5": "s",
    "rise_time": "s",
    "peak_time": "s",
    "overshoot": "%",
}
_HEADERS = {"settling_time_2": "settling time 2 %", "settling_time_5": "settling time 5 %"}


def header(key: str, units: dict[str, str] | None = None) -> str:
    """A column heading with its unit (:data:`METRIC_UNITS` and ``units``):
    ``settling_time_2`` -> ``settling time 2 % [s]``."""
    unit = {**METRIC_UNITS, **(units or {})}.get(key, "")
    text = _HEADERS.get(key, key.replace("_", " "))
    return f"{text} [{unit}]" if unit else text


def rows_table(
    key: str, title: str, note: str = "", units: dict[str, str] | None = None
) -> TableMaker:
    """A table of the results' list of flat dicts at ``key`` (e.g. the bench's ``table``);
    ``units``: of columns beyond the step metrics, e.g. ``{"iae": "V*s"}``."""

    def make(r: dict) -> Table | None:
        data = lookup(r, key)
        if not isinstance(data, list) or not data or not isinstance(data[0], dict):
            return None
        keys = [
            k for k in data[0] if isinstance(data[0][k], int | float | str | bool | list | None)
        ]
        # names first (scenario, controller, ...), numbers, long text last: JSON objects come
        # back with sorted keys, so the order is set here
        cols = (
            [k for k in _FIRST if k in keys]
            + [k for k in keys if k not in _FIRST + _LAST]
            + [k for k in _LAST if k in keys]
        )
        rows = [[cell(c, d.get(c)) for c in cols] for d in data]
        return Table(title, [header(c, units) for c in cols], rows, note)

    return make


def cell(key: str, value: Any) -> str:
    """A table cell; an undefined settling time reads "not settled", not "n/a"."""
    undefined = value is None or isinstance(value, float) and value != value
    if key.startswith("paper") and undefined:
        return "— (not in the paper)"
    if "settl" in key and undefined:
        return "not settled"
    return fmt(value)
