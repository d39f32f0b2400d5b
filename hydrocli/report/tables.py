"""Table helpers of the stage sections: nested and per-row tables, headers with units, cells."""

from __future__ import annotations

from typing import Any

from hydrocli.report.spec import MISSING, Table, fmt, lookup

__all__ = ["MPa", "LPM", "METRIC_UNITS", "nested_table", "rows_table", "header", "cell"]

MPa = 1e-6
LPM = 6e4


# --------------------------------------------------------------------------- helpers
def nested_table(
    key: str, title: str, columns: tuple[tuple[str, str, float, str], ...] = (), note: str = ""
) -> Any:
    """A table factory for a results dict of dicts (rows = outer keys).

    ``columns``: (inner dotted key, header, scale, format); default every scalar inner key.

    Parameters
    ----------
    key : str
        Dotted key of the dict of dicts in the results.
    title : str
        Table title.
    columns : tuple of (str, str, float, str), optional
        The columns to show.
    note : str, optional
        Shown under the table.

    Returns
    -------
    callable
        ``make(results) -> Table or None``.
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
    """A column heading with its unit: ``settling_time_2`` -> ``settling time 2 % [s]``.

    Parameters
    ----------
    key : str
        The column's results key.
    units : dict of str to str, optional
        Units of further keys (beside :data:`METRIC_UNITS`).

    Returns
    -------
    str
    """
    unit = {**METRIC_UNITS, **(units or {})}.get(key, "")
    text = _HEADERS.get(key, key.replace("_", " "))
    return f"{text} [{unit}]" if unit else text


def rows_table(key: str, title: str, note: str = "", units: dict[str, str] | None = None) -> Any:
    """A table factory for a results list of flat dicts (e.g. ``bench``'s ``table``).

    Columns: names first (scenario, controller, ...), numbers, long text last -- JSON objects
    come back with sorted keys, so the order is set here.

    Parameters
    ----------
    key : str
        Dotted key of the list in the results.
    title : str
        Table title.
    note : str, optional
        Shown under the table.
    units : dict of str to str, optional
        Units of columns beyond the step metrics (:data:`METRIC_UNITS`), e.g. ``{"iae": "V*s"}``.

    Returns
    -------
    callable
        ``make(results) -> Table or None``.
    """

    def make(r: dict) -> Table | None:
        data = lookup(r, key)
        if not isinstance(data, list) or not data or not isinstance(data[0], dict):
            return None
        keys = [
            k for k in data[0] if isinstance(data[0][k], int | float | str | bool | list | None)
        ]
        cols = (
            [k for k in _FIRST if k in keys]
            + [k for k in keys if k not in _FIRST + _LAST]
            + [k for k in _LAST if k in keys]
        )
        rows = [[cell(c, d.get(c)) for c in cols] for d in data]
        return Table(title, [header(c, units) for c in cols], rows, note)

    return make


def cell(key: str, value: Any) -> str:
    """A table cell; an undefined settling time reads "not settled", not "n/a".

    Parameters
    ----------
    key : str
        The column's key.
    value : object
        The value.

    Returns
    -------
    str
    """
    undefined = value is None or isinstance(value, float) and value != value
    if key.startswith("paper") and undefined:
        return "— (not in the paper)"
    if "settl" in key and undefined:
        return "not settled"
    return fmt(value)
