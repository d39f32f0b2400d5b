"""Key results across output folders: one row per run, one column per chosen result key.

``hydrocli runs results/nightly/*`` reads every artefact of each folder and shows the chosen
``results`` keys side by side (like ``dvc exp show``), as text, JSON or CSV, and draws a trend
figure (one panel per numeric key, runs in the order given) for nightly baselines.

Keys are ``<stage>.<dotted key>`` with ``[i]`` for list elements -- the spelling of
``hydrocli compare`` -- and may be globs (:mod:`fnmatch`: ``tune.metrics.*.pid.step.settling*``);
a glob becomes one column per key it matches, in the order met.  Each column has its SI unit
(the stage's declared result unit, or the step metric's or model parameter's).

A folder given twice -- ``results/nightly/latest`` is a link to a dated run, the nightly
baseline a copy of one (its :data:`BASELINE_MARKER` names the run it was copied from) -- is
one run, not two points of the trend: the later mention is skipped, and said so.
"""

from __future__ import annotations

import csv
import fnmatch
import io
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from hydrocli import artefacts
from hydrocli.compare import artefact_files
from hydrocli.errors import InputError
from hydrocli.stages.orthogonal.params import UNITS as PARAMETER_UNITS
from hydrocli.stages.registry import STAGES

__all__ = [
    "BASELINE_MARKER",
    "DEFAULT_KEYS",
    "RunsTable",
    "collect",
    "results_of",
    "trend_figure",
    "unit_of",
]

#: A file in a copied output folder (pipelines/nightly.sh's baseline) holding the path of the
#: folder it was copied from.
BASELINE_MARKER = ".hydrocli-copy-of"
#: Units of the step metrics (:mod:`hydrocli.control.metrics`) by their key.
STEP_UNITS = {
    "settling_time_2": "s",
    "settling_time_5": "s",
    "rise_time": "s",
    "peak_time": "s",
    "overshoot": "%",
}

#: The key results a nightly baseline is watched for, when no ``--key`` is given.
DEFAULT_KEYS = (
    "sizing.max_load_pressure",
    "pressure_sweep.optimal_pressure",
    "identify.parameters.*",
    "tune.metrics.unit_step.*.step.settling_time_2",
    "tune.metrics.unit_step.*.step.overshoot",
    "bench.controllers.*.step.settling_time_2",
)


@dataclass
class RunsTable:
    """Rows = runs (output folders), columns = result keys."""

    runs: list[str]
    keys: list[str]
    values: list[dict[str, Any]] = field(default_factory=list)  # per run; a key it lacks: absent
    skipped: list[str] = field(default_factory=list)  # folders left out, each with why

    def header(self, key: str) -> str:
        """``key [unit]`` (``key`` when it has none)."""
        unit = unit_of(key)
        return f"{key} [{unit}]" if unit else key

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form: ``keys``, their ``units``, the ``skipped`` folders and one
        ``{"run", "results"}`` per row (absent: null).
        """
        return {
            "keys": self.keys,
            "units": {k: unit_of(k) for k in self.keys},
            "skipped": self.skipped,
            "runs": [
                {"run": r, "results": {k: v.get(k) for k in self.keys}}
                for r, v in zip(self.runs, self.values, strict=True)
            ],
        }

    def to_csv(self) -> str:
        """CSV text: a ``run`` column, then one column per key headed ``key [unit]``
        (absent: empty).
        """
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["run", *(self.header(k) for k in self.keys)])
        for run, vals in zip(self.runs, self.values, strict=True):
            w.writerow([run, *(_csv_cell(vals.get(k)) for k in self.keys)])
        return buf.getvalue()

    def to_text(self) -> str:
        """An aligned text table, keys (with units) as columns (absent: ``-``)."""
        rows = [["run", *(self.header(k) for k in self.keys)]] + [
            [run, *(_text_cell(vals.get(k)) for k in self.keys)]
            for run, vals in zip(self.runs, self.values, strict=True)
        ]
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
        lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
        return "\n".join(line.rstrip() for line in lines)


def _csv_cell(v: Any) -> str:
    if v is None:
        return ""
    return repr(v) if isinstance(v, float) else str(v)


def _text_cell(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    return str(v)


def results_of(folder: Path) -> dict[str, Any]:
    """Every scalar result of every artefact in an output folder, flattened."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: not an output folder")
    out: dict[str, Any] = {}
    for rel in artefact_files(folder):
        art = artefacts.read(folder / rel)
        _flatten(art.stage, art.results, out)
    return out


def _flatten(key: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f"{key}.{k}", v, out)
    elif isinstance(value, list) and any(isinstance(v, dict | list) for v in value):
        for i, v in enumerate(value):
            _flatten(f"{key}[{i}]", v, out)
    else:
        out[key] = value


def collect(folders: list[Path], keys: list[str] | None = None) -> RunsTable:
    """The table of ``keys`` (globs) across ``folders``."""
    if not folders:
        raise InputError("runs: give at least one output folder")
    folders, skipped = _distinct(folders)
    patterns = list(keys or DEFAULT_KEYS)
    values = [results_of(Path(f)) for f in folders]
    columns: list[str] = []
    for pattern in patterns:
        found = [k for vals in values for k in vals if fnmatch.fnmatchcase(k, pattern)]
        if not found and keys:
            raise InputError(
                f"--key {pattern!r}: no run has such a result (keys look like "
                f"'tune.metrics.unit_step.pid.step.settling_time_2'; 'hydrocli show' lists them)"
            )
        columns += [k for k in dict.fromkeys(found) if k not in columns]
    return RunsTable([str(f) for f in folders], columns, values, skipped)


def _distinct(folders: list[Path]) -> tuple[list[Path], list[str]]:
    """The folders less a second mention of one run: a link to a folder given (or the same
    folder twice), or a copy whose :data:`BASELINE_MARKER` names a folder given."""
    given = {Path(f).resolve() for f in folders}
    seen: dict[Path, Path] = {}
    keep, skipped = [], []
    for f in map(Path, folders):
        real = f.resolve()
        copy_of = _copied_from(f)
        if real in seen:
            skipped.append(f"{f}: the same run as {seen[real]} (skipped)")
        elif copy_of is not None and copy_of != real and copy_of in given:
            skipped.append(f"{f}: a copy of {copy_of} (skipped)")
        else:
            seen[real] = f
            keep.append(f)
    return keep, skipped


def _copied_from(folder: Path) -> Path | None:
    try:
        text = (folder / BASELINE_MARKER).read_text(encoding="utf-8").strip()
    except (OSError, UnicodeError):
        return None
    return Path(text).resolve() if text else None


def unit_of(key: str) -> str:
    """The SI unit of a result key (``""`` when dimensionless, text or unknown): the stage's
    declared unit of the top-level key, else that of the step metric or model parameter the
    key ends in."""
    parts = [p for p in re.split(r"[.\[\]]", key) if p]
    if len(parts) < 2:
        return ""
    declared = STAGES[parts[0]].result_keys.get(parts[1]) if parts[0] in STAGES else None
    if declared is not None and declared.unit not in ("", "SI"):
        return declared.unit
    leaf = parts[-1]
    if leaf in STEP_UNITS:
        return STEP_UNITS[leaf]
    if declared is not None and declared.unit == "SI":
        return PARAMETER_UNITS.get(leaf, "")
    return ""


def trend_figure(table: RunsTable) -> Any:
    """One panel per numeric key: its value over the runs, in the order given."""
    numeric = [
        k
        for k in table.keys
        if any(_is_number(v.get(k)) for v in table.values)
        and all(v.get(k) is None or _is_number(v.get(k)) for v in table.values)
    ]
    if not numeric:
        raise InputError("runs --trend: none of the chosen keys is a number")
    labels = [Path(r).name or r for r in table.runs]
    fig = Figure(figsize=(8, 1.9 * len(numeric) + 0.8), layout="constrained")
    axes = fig.subplots(len(numeric), 1, sharex=True, squeeze=False)[:, 0]
    x = list(range(len(labels)))
    for ax, key in zip(axes, numeric, strict=True):
        y = [float(v[key]) if _is_number(v.get(key)) else math.nan for v in table.values]
        ax.plot(x, y, "o-", lw=1, ms=4)
        ax.set_title(table.header(key), fontsize=8, loc="left")
        ax.grid(alpha=0.3)
    axes[-1].set_xticks(x, labels, rotation=30, ha="right", fontsize=8)
    fig.suptitle("key results across runs", fontsize=10)
    return fig


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)
