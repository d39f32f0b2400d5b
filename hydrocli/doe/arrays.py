"""Standard orthogonal arrays by name, taken from pyDOE3's Taguchi tables.

pyDOE3 (1.6) labels a few of its tables with a different mix of levels than the columns hold
(``"L27(2^1 3^12)"`` is all 3-level, ``"L36(3^23)"`` is 2^11 3^12) and its ``"L64(2^31)"`` is
not orthogonal; here every array is named after the levels its columns actually hold
(``L<runs>(<levels>^<count> ...)``), and only arrays whose every pair of columns is balanced are
offered.  The classical L18(2^1 3^7) is built from pyDOE3's L18(6^1 3^6) by the replacement
method: the 6-level column becomes a 2-level and a 3-level column (6 = 2 x 3 full factorial),
which keeps every pair of columns balanced.
"""

from __future__ import annotations

import itertools
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pyDOE3

from hydrocli.doe.levels import LEVELS, assign, names, resolve, smallest_fitting_name, standard_name

__all__ = [
    "LEVELS",
    "resolve",
    "smallest_fitting_name",
    "Array",
    "column_levels",
    "standard_name",
    "catalogue",
    "names",
    "get",
    "assign",
    "smallest_fitting",
    "is_orthogonal",
]


#: pyDOE3 tables to skip: ``L64(2^31)`` in pyDOE3 1.6 has unbalanced column pairs.
_SKIP = {"L64(2^31)"}


@dataclass(frozen=True)
class Array:
    """One orthogonal array.

    Attributes
    ----------
    name : str
        Standard name, e.g. ``"L16(4^5)"``.
    table : np.ndarray
        Runs x columns matrix of zero-based levels.
    """

    name: str
    table: np.ndarray

    @property
    def runs(self) -> int:
        """Number of runs (rows)."""
        return int(self.table.shape[0])

    @property
    def levels(self) -> tuple[int, ...]:
        """Number of levels of each column."""
        return column_levels(self.table)


def column_levels(table: np.ndarray) -> tuple[int, ...]:
    """Number of distinct levels in each column of ``table`` (runs x columns, zero-based)."""
    return tuple(int(np.unique(table[:, j]).size) for j in range(table.shape[1]))


def _split_first_column(table: np.ndarray, a: int, b: int) -> np.ndarray:
    """Replace an (a*b)-level first column by an a-level and a b-level column."""

    col = table[:, 0]
    return np.column_stack([col // b, col % b, table[:, 1:]])


@lru_cache(maxsize=1)
def catalogue() -> dict[str, Array]:
    """All offered arrays, smallest first, keyed by standard name."""

    found: dict[str, Array] = {}
    for raw in pyDOE3.list_orthogonal_arrays():
        if raw in _SKIP:
            continue
        table = np.asarray(pyDOE3.get_orthogonal_array(raw), dtype=np.int64)
        arrays = [table]
        if raw.startswith("L18(6^1"):
            arrays.append(_split_first_column(table, 2, 3))
        for t in arrays:
            t = np.ascontiguousarray(t)
            t.setflags(write=False)
            name = standard_name(t.shape[0], column_levels(t))
            found[name] = Array(name, t)
    # Among equal run counts prefer fewer levels per column (L16(2^15) before L16(4^5),
    # the classical L18(2^1 3^7) before L18(3^6 6^1)).
    order = sorted(found.values(), key=lambda a: (a.runs, max(a.levels), a.name))
    return {a.name: a for a in order}


def get(name: str) -> Array:
    """An array by name: ``"L16(4^5)"``; the order of the level terms and spaces do not matter.

    ``"L18(6^1 3^6)"`` works; a bare ``"L9"`` works when only one array has that many runs.  A
    ``ValueError`` names the known arrays.
    """
    return catalogue()[resolve(name)]


def smallest_fitting(level_counts: Sequence[int]) -> Array:
    """The smallest offered array with a column of the right level count for every factor.

    A ``ValueError`` says what was asked for when none fits.
    """
    return catalogue()[smallest_fitting_name(level_counts)]


def is_orthogonal(table: np.ndarray) -> bool:
    """True if every pair of columns holds each of its level pairs equally often."""
    table = np.asarray(table)
    levels = column_levels(table)
    for i, j in itertools.combinations(range(table.shape[1]), 2):
        pairs = Counter(zip(table[:, i].tolist(), table[:, j].tolist(), strict=True))
        if len(pairs) != levels[i] * levels[j] or len(set(pairs.values())) != 1:
            return False
    return True
