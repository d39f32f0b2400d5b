"""Tables: imported recordings (CSV in the dialects data loggers write, or HDF5 columns) and
exported CSV and MATLAB files.

The one artefact module that needs pandas and scipy.io, kept apart so that ``status`` (which
hashes an imported file, never parses it) does not load them.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pandas as pd
import scipy.io

from hydrocli.artefacts.files import _atomic, _short
from hydrocli.artefacts.hdf5 import MAX_DATASET_BYTES
from hydrocli.errors import ArtefactError, InputError

__all__ = ["read_table", "read_signals", "write_csv", "write_mat"]


def read_table(path: Path) -> pd.DataFrame:
    """Read a CSV table (an imported recording, ``orthogonal --from-table``).

    Accepted: leading ``#`` metadata lines (skipped), a comma, semicolon or tab delimiter (the
    header line decides) and, with a semicolon or tab, a decimal comma (``1,25``) as
    spreadsheet exports in many locales write it.  Bad input is an InputError.
    """
    try:
        dialect = _csv_dialect(path)
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except (OSError, UnicodeError) as exc:
        raise InputError(f"{path}: cannot read as CSV ({_short(exc)})") from None
    try:
        return pd.read_csv(path, **dialect)
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except Exception as exc:  # pandas raises many parser errors
        raise InputError(f"{path}: cannot read as CSV ({_short(exc)})") from None


def _csv_dialect(path: Path) -> dict[str, Any]:
    """``pandas.read_csv`` keywords for this file's dialect; refuse a header naming a column
    twice (pandas would silently rename the second ``x.1``)."""
    skip = 0
    with open(path, newline="", encoding="utf-8", errors="replace") as f:
        line = f.readline(1 << 20)
        while line.lstrip().startswith("#"):
            skip += 1
            line = f.readline(1 << 20)
        sample = f.readline(1 << 20)
    sep = max((",", ";", "\t"), key=line.count) if line.strip() else ","
    header = next(csv.reader([line], delimiter=sep), [])
    seen: dict[str, int] = {}
    for i, name in enumerate(header, 1):
        if name in seen:
            raise InputError(
                f"{path}: column {name!r} appears twice in the header (columns {seen[name]} "
                f"and {i}); rename one"
            )
        seen[name] = i
    decimal = "," if sep != "," and re.search(r"\d,\d", sample) else "."
    return {"skiprows": skip, "sep": sep, "decimal": decimal}


def read_signals(path: Path) -> dict[str, np.ndarray]:
    """The columns of a recorded data file, as read: CSV by header name, HDF5 every 1-D
    dataset by its path in the file (``"run1/force"``); the caller checks names and sampling."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: data file not found")
    if path.suffix.lower() in (".h5", ".hdf5", ".hdf"):
        cols: dict[str, np.ndarray] = {}
        try:
            with h5py.File(path, "r") as f:
                f.visititems(lambda n, o: _imported_column(path, n, o, cols))
        except ArtefactError as exc:
            raise InputError(exc.message) from None
        except (OSError, ValueError, TypeError) as exc:
            raise InputError(f"{path}: cannot read as HDF5 ({_short(exc)})") from None
        return cols
    table = read_table(path)
    return {str(c): table[c].to_numpy() for c in table.columns}


def _imported_column(path: Path, name: str, obj: Any, cols: dict[str, np.ndarray]) -> None:
    """Collect a 1-D dataset of an imported file."""
    if not isinstance(obj, h5py.Dataset) or obj.ndim != 1:
        return
    # never read data stored outside the file: an untrusted recording could point at any file
    if obj.external or obj.is_virtual:
        raise ArtefactError(f"{path}: dataset {name!r} is stored outside the file (refused)")
    if (obj.size or 0) * obj.dtype.itemsize > MAX_DATASET_BYTES:
        raise ArtefactError(f"{path}: dataset {name!r} is larger than the import limit")
    cols[name] = obj[...]


def write_csv(path: Path, frame: pd.DataFrame) -> None:
    """Write a DataFrame as CSV atomically (shortest round-trip floats, NaN as "NaN")."""
    with _atomic(path) as tmp:
        frame.to_csv(tmp, index=False, na_rep="NaN", lineterminator="\n")


def write_mat(path: Path, variables: dict[str, Any]) -> None:
    """Write MATLAB variables (name -> value) as a compressed v5 .mat file, atomically."""
    with _atomic(path) as tmp, open(tmp, "wb") as f:
        scipy.io.savemat(f, variables, long_field_names=True, oned_as="column", do_compression=True)
