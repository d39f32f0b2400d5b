"""Export an artefact for people who live in other tools: a folder of CSVs, or a MATLAB .mat.

CSV (``--format csv``): a folder (default ``<artefact>-csv/`` beside the artefact) holding

- ``scalars.csv`` -- every 0-D dataset: ``dataset, value, units, description``;
- one table per record: per HDF5 group and length of its 1-D datasets (``checks.csv``;
  ``unit_step__pid.csv``; the root group is ``data.csv``; a group with 1-D datasets of several
  lengths gives ``<group>_n<N>.csv``), one column per dataset headed ``name [units]`` (just
  ``name`` when unitless).  A record's time axis -- ``t`` of its group or of the nearest
  enclosing group, same length -- is its first column, so time and signals never need joining
  (``unit_step/t`` heads ``unit_step__pid.csv``, ``unit_step__bppid.csv``, ...); 2-D per-sample
  datasets of a record (``gains``: samples x 3) join it as ``gains_0``, ``gains_1``, ...;
- one CSV per other 2-D dataset (``<group>__<name>.csv``), rows along the first axis, columns
  ``name_0 [units]``, ``name_1 [units]``, ...; higher-dimensional datasets are flattened to 2-D
  along the first axis (``index.csv`` keeps the true shape);
- names never collide silently: a table whose file name another took first (groups ``a/b``
  and ``a__b`` both give ``a__b.csv``) becomes ``a__b_2.csv``, a column whose header another
  dataset of the table took (1-D ``gains_0`` beside 2-D ``gains``) becomes ``gains_2_0``, ...,
  in sorted-path order (the same on every export);
- ``index.csv`` -- where each dataset went: ``dataset, file, column, shape, units,
  description`` (a time axis shared by several records has one row per table);
- ``results.json`` and ``provenance.json`` -- the stage's key results and provenance.

Numbers are written in their shortest exact (round-trip) form, NaN as ``NaN``.

MAT (``--format mat``, default ``<artefact>.mat`` beside it; MATLAB v5 via
:func:`scipy.io.savemat`): one variable per dataset, its path mapped to a valid MATLAB name
(``step/y`` -> ``step_y``: letters, digits and ``_``, starting with a letter, at most 63
characters, never a keyword; clashes get ``_2``, ``_3``...).  1-D datasets are column vectors,
string arrays cell arrays.  Beside them: structs ``units``, ``descriptions`` and
``dataset_paths`` (variable name -> units / description / original path), and the character
arrays ``stage``, ``results_json`` and ``provenance_json`` (MATLAB: ``jsondecode``).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from hydrocli import artefacts
from hydrocli.artefacts import tables as table_files
from hydrocli.errors import InputError

__all__ = ["ExportResult", "default_output", "export", "to_csv", "matlab_name", "mat_variables"]

FORMATS = ("csv", "mat")
MATLAB_NAMELENGTHMAX = 63
MATLAB_KEYWORDS = frozenset(
    "break case catch classdef continue else elseif end for function global if otherwise "
    "parfor persistent return spmd switch try while".split()
)
MAT_RESERVED = frozenset(
    {"units", "descriptions", "dataset_paths", "stage", "results_json", "provenance_json"}
)


@dataclass
class ExportResult:
    """What an export wrote: the output path (file or folder) and every file in it.

    Parameters
    ----------
    artefact : pathlib.Path
        The exported artefact.
    format : str
        ``"csv"`` or ``"mat"``.
    output : pathlib.Path
        The CSV folder or the ``.mat`` file.
    files : list of pathlib.Path, optional
        Every file written.
    """

    artefact: Path
    format: str
    output: Path
    files: list[Path] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form (paths as strings)."""
        return {
            "artefact": str(self.artefact),
            "format": self.format,
            "output": str(self.output),
            "files": [str(p) for p in self.files],
        }


def default_output(artefact: Path, fmt: str) -> Path:
    """``results/x/sizing.h5`` -> ``results/x/sizing-csv/`` or ``results/x/sizing.mat``.

    Parameters
    ----------
    artefact : pathlib.Path
        The artefact file.
    fmt : {"csv", "mat"}
        Export format.
    """
    artefact = Path(artefact)
    if fmt == "csv":
        return artefact.with_name(artefact.stem + "-csv")
    return artefact.with_suffix(".mat")


def export(artefact: Path, fmt: str, output: Path | None = None) -> ExportResult:
    """Export an artefact as a folder of CSVs or a MATLAB .mat file.

    Parameters
    ----------
    artefact : Path
        A ``.h5`` artefact written by a stage.
    fmt : {"csv", "mat"}
    output : Path, optional
        Folder (csv) or file (mat); see :func:`default_output`.

    Raises
    ------
    InputError
        Unknown format (exit 2).
    ArtefactError
        The artefact is missing or corrupt (exit 3).
    EnvironmentFailure
        The default destination leads out of the artefact's folder through a symbolic link.
    """
    if fmt not in FORMATS:
        raise InputError(f"--format {fmt!r}: expected one of {', '.join(FORMATS)}")
    art = artefacts.read(Path(artefact))
    out = Path(output) if output is not None else default_output(Path(artefact), fmt)
    if output is None:  # beside the artefact, in a folder someone else may have written
        artefacts.confine(out / "index.csv" if fmt == "csv" else out, Path(artefact).parent)
    result = ExportResult(Path(artefact), fmt, out)
    if fmt == "csv":
        result.files = to_csv(art, out)
    else:
        table_files.write_mat(out, mat_variables(art))
        result.files = [out]
    return result


# --------------------------------------------------------------------------- CSV
def _header(name: str, units: str) -> str:
    return f"{name} [{units}]" if units else name


def _group_and_name(path: str) -> tuple[str, str]:
    group, _, name = path.rpartition("/")
    return group, name


def _file_stem(group: str) -> str:
    stem = group.replace("/", "__") if group else "data"
    # never shadow the fixed files of the folder
    return f"group_{stem}" if stem in ("scalars", "index") else stem


def _time_axis(art: artefacts.Artefact, group: str, length: int) -> str | None:
    """The record's time axis: ``t`` of the group or of the nearest enclosing group that has
    one of the same length (``unit_step/t`` for ``unit_step/pid/y``)."""
    parts = group.split("/") if group else []
    for i in range(len(parts), -1, -1):
        path = "/".join([*parts[:i], "t"])
        arr = art.data.get(path)
        if arr is not None and np.ndim(arr) == 1 and np.shape(arr)[0] == length:
            return path
    return None


def _unique(name: str, units: str, taken: Any) -> str:
    """``name``, or ``name_2``, ``name_3``, ... -- the first whose header is not taken."""
    base, k = name, 1
    while _header(name, units) in taken:
        k += 1
        name = f"{base}_{k}"
    return name


#: Files of the CSV folder that no table may take.
_FIXED_FILES = ("scalars.csv", "index.csv")


class _Tables:
    """The CSV tables being laid out: file -> header -> column, and where each dataset went
    (a taken file name or header gets ``_2``, ``_3``, ...: the module docstring)."""

    def __init__(self, art: artefacts.Artefact):
        self.art = art
        self.columns: dict[str, dict[str, Any]] = {}
        self.index: list[dict[str, Any]] = []
        self.lengths: dict[str, set[int]] = {}
        self.owners: dict[str, tuple] = {f: ("fixed", f) for f in _FIXED_FILES}
        self.files: dict[tuple, str] = {}
        self.headers: dict[str, dict[str, Any]] = {}  # file -> header -> what it holds
        for path in art.data:
            if np.ndim(art.data[path]) == 1:
                group = _group_and_name(path)[0]
                self.lengths.setdefault(group, set()).add(np.shape(art.data[path])[0])

    def _claim(self, owner: tuple, stem: str) -> str:
        if owner not in self.files:
            name = _unique(stem, "", {f[: -len(".csv")] for f in self.owners})
            self.owners[f"{name}.csv"] = owner
            self.files[owner] = f"{name}.csv"
        return self.files[owner]

    def file(self, group: str, length: int) -> str:
        stem = _file_stem(group)
        if len(self.lengths.get(group, ())) > 1:
            stem += f"_n{length}"
        return self._claim(("record", group, length), stem)

    def matrix_file(self, path: str) -> str:
        return self._claim(("matrix", path), _file_stem(path))

    def row(self, path: str) -> dict[str, Any]:
        arr = np.asarray(self.art.data[path])
        return {
            "dataset": path,
            "shape": "x".join(map(str, arr.shape)) or "scalar",
            "units": self.art.units.get(path, ""),
            "description": self.art.descriptions.get(path, ""),
        }

    def add(self, file: str, path: str, name: str, values: Any) -> None:
        units = self.art.units.get(path, "")
        taken = self.headers.setdefault(file, {})
        if path in taken.values():  # a time axis shared by the record's signals: once
            return
        header = _header(_unique(name, units, taken), units)
        taken[header] = path
        self.columns.setdefault(file, {})[header] = values
        self.index.append({**self.row(path), "file": file, "column": header})

    def add_columns(self, file: str, path: str, name: str, flat: np.ndarray) -> None:
        """A 2-D dataset as columns ``name_0``, ``name_1``, ...; ``name_2_0``, ... if taken."""
        units = self.art.units.get(path, "")
        taken = self.headers.setdefault(file, {})
        base, k = name, 1
        while any(_header(f"{name}_{j}", units) in taken for j in range(flat.shape[1])):
            k += 1
            name = f"{base}_{k}"
        for j in range(flat.shape[1]):
            header = _header(f"{name}_{j}", units)
            taken[header] = (path, j)
            self.columns.setdefault(file, {})[header] = flat[:, j]
        self.index.append({**self.row(path), "file": file, "column": _header(f"{name}_*", units)})

    def add_record(self, group: str, length: int, path: str) -> str:
        """A 1-D signal into its record's table, with the record's time axis first."""
        file = self.file(group, length)
        time = _time_axis(self.art, group, length)
        if time is not None:
            self.add(file, time, "t", self.art.data[time])
        self.add(file, path, _group_and_name(path)[1], self.art.data[path])
        return file


def to_csv(art: artefacts.Artefact, folder: Path) -> list[Path]:
    """Write the CSV folder described in the module docstring; return the files written.

    Parameters
    ----------
    art : hydrocli.artefacts.Artefact
        The artefact to export.
    folder : pathlib.Path
        Destination folder (created).

    Raises
    ------
    hydrocli.errors.InputError
        If ``folder`` exists and is not a folder.
    """
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{folder}: exists and is not a folder (CSV export writes a folder)")
    tables = _Tables(art)
    scalars: list[dict[str, Any]] = []
    times = {_time_axis(art, *_group_len(art, p)) for p in art.data if np.ndim(art.data[p]) == 1}
    for path in sorted(art.data):
        arr = np.asarray(art.data[path])
        group, name = _group_and_name(path)
        if arr.ndim == 0:
            row = tables.row(path)
            scalars.append({k: row[k] for k in ("dataset", "units", "description")})
            scalars[-1]["value"] = arr.item()
            tables.index.append({**row, "file": "scalars.csv", "column": "value"})
        elif arr.ndim == 1 and not (path in times and _only_time(tables, path)):
            tables.add_record(group, arr.shape[0], path)
    for path in sorted(art.data):  # 2-D and higher: per-sample columns of a record, or a file
        arr = np.asarray(art.data[path])
        if arr.ndim < 2:
            continue
        group, name = _group_and_name(path)
        flat = arr.reshape(arr.shape[0], -1)
        record = _time_axis(art, group, arr.shape[0])
        file = tables.file(group, arr.shape[0]) if record else tables.matrix_file(path)
        if record:
            tables.add(file, record, "t", art.data[record])
        tables.add_columns(file, path, name, flat)
    frames = {name: pd.DataFrame(cols) for name, cols in tables.columns.items()}
    if scalars:
        frames["scalars.csv"] = pd.DataFrame(
            scalars, columns=["dataset", "value", "units", "description"]
        )
    frames["index.csv"] = pd.DataFrame(
        tables.index, columns=["dataset", "file", "column", "shape", "units", "description"]
    )
    written: list[Path] = []
    for name in sorted(frames):
        table_files.write_csv(folder / name, frames[name])
        written.append(folder / name)
    for name, obj in (("results.json", art.results), ("provenance.json", art.provenance)):
        artefacts.write_json(folder / name, obj)
        written.append(folder / name)
    return written


def _group_len(art: artefacts.Artefact, path: str) -> tuple[str, int]:
    return _group_and_name(path)[0], int(np.shape(art.data[path])[0])


def _only_time(tables: _Tables, path: str) -> bool:
    """A time axis whose own group has no other signal of its length: it appears only in the
    records of the groups below (``unit_step/t`` in ``unit_step__pid.csv``, ...)."""
    group, length = _group_len(tables.art, path)
    siblings = [
        p
        for p, v in tables.art.data.items()
        if p != path
        and _group_and_name(p)[0] == group
        and np.ndim(v) in (1, 2)
        and np.shape(v)[0] == length
    ]
    below = [
        p
        for p, v in tables.art.data.items()
        if np.ndim(v) >= 1
        and _group_and_name(p)[0] != group
        and _time_axis(tables.art, _group_and_name(p)[0], np.shape(v)[0]) == path
    ]
    return not siblings and bool(below)


# --------------------------------------------------------------------------- MAT
def matlab_name(path: str, taken: set[str]) -> str:
    """Map a dataset path to a valid, unused MATLAB variable / field name.

    >>> matlab_name("step/y", set())
    'step_y'
    >>> matlab_name("2nd order/end", set())
    'x2nd_order_end'

    Parameters
    ----------
    path : str
        Dataset path inside the artefact.
    taken : set of str
        Names already used (the new name is added).
    """
    name = re.sub(r"[^A-Za-z0-9_]", "_", path).strip("_") or "x"
    if not name[0].isalpha():
        name = "x" + name
    name = name[:MATLAB_NAMELENGTHMAX]
    if name in MATLAB_KEYWORDS or name in MAT_RESERVED:
        name = name[: MATLAB_NAMELENGTHMAX - 1] + "_"
    base, n = name, 1
    while name in taken:
        n += 1
        suffix = f"_{n}"
        name = base[: MATLAB_NAMELENGTHMAX - len(suffix)] + suffix
    taken.add(name)
    return name


def _mat_value(value: Any) -> Any:
    arr = np.asarray(value)
    if arr.dtype.kind in "US":
        if arr.ndim == 0:
            return str(arr.item())
        cells = np.empty(arr.shape, dtype=object)
        for idx in np.ndindex(arr.shape):
            cells[idx] = str(arr[idx])
        return cells.reshape(-1, 1) if arr.ndim == 1 else cells
    return arr


def mat_variables(art: artefacts.Artefact) -> dict[str, Any]:
    """The variables of the .mat export, MATLAB name -> value (see the module docstring).

    Parameters
    ----------
    art : hydrocli.artefacts.Artefact
        The artefact to export.
    """
    taken: set[str] = set()
    variables: dict[str, Any] = {}
    units: dict[str, str] = {}
    descriptions: dict[str, str] = {}
    paths: dict[str, str] = {}
    for path in sorted(art.data):
        name = matlab_name(path, taken)
        variables[name] = _mat_value(art.data[path])
        units[name] = art.units.get(path, "")
        descriptions[name] = art.descriptions.get(path, "")
        paths[name] = path
    variables.update(
        units=units,
        descriptions=descriptions,
        dataset_paths=paths,
        stage=art.stage,
        results_json=json.dumps(art.results, sort_keys=True, default=artefacts.json_default),
        provenance_json=json.dumps(art.provenance, sort_keys=True, default=artefacts.json_default),
    )
    return variables
