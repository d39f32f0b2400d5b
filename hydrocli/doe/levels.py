"""The offered orthogonal arrays by name and column levels, without numpy or pyDOE3.

pyDOE3 loads scipy.stats (~0.5 s): names are resolved and designs fitted from this table alone,
so validating a manifest builds no array (:mod:`hydrocli.doe.arrays` builds them; a test checks
the table equals the arrays it builds).
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Sequence
from typing import Any

__all__ = ["names", "LEVELS", "standard_name", "resolve", "assign", "smallest_fitting_name"]


def names() -> list[str]:
    """Standard names of the offered arrays, smallest first."""
    return list(LEVELS)


#: The column levels of every offered array, smallest first (the order of :func:`catalogue`):
#: names are resolved and designs fitted from this table alone, without numpy or pyDOE3 (which
#: loads scipy.stats, ~0.7 s), so validating a manifest builds no array.  Tested to equal the
#: arrays built from pyDOE3.
LEVELS: dict[str, tuple[int, ...]] = {
    "L4(2^3)": (2,) * 3,
    "L8(2^7)": (2,) * 7,
    "L9(3^4)": (3,) * 4,
    "L12(2^11)": (2,) * 11,
    "L16(2^15)": (2,) * 15,
    "L16(4^5)": (4,) * 5,
    "L18(2^1 3^7)": (2,) + (3,) * 7,
    "L18(3^6 6^1)": (6,) + (3,) * 6,
    "L25(5^6)": (5,) * 6,
    "L27(3^13)": (3,) * 13,
    "L32(2^31)": (2,) * 31,
    "L32(2^1 4^9)": (2,) + (4,) * 9,
    "L36(2^11 3^12)": (2,) * 11 + (3,) * 12,
    "L50(2^1 5^11)": (2,) + (5,) * 11,
    "L54(2^1 3^25)": (2,) + (3,) * 25,
    "L64(4^21)": (4,) * 21,
    "L81(3^40)": (3,) * 40,
}


def standard_name(runs: int, levels: Sequence[int]) -> str:
    """``L<runs>(2^1 3^7)``: level counts in increasing order with their multiplicities."""
    counts = sorted(Counter(levels).items())
    return f"L{runs}(" + " ".join(f"{s}^{n}" for s, n in counts) + ")"


_NAME = re.compile(r"^L(\d+)(?:\((.*)\))?$")


def _parse(name: str) -> tuple[int, frozenset | None] | None:
    """``"L18(6^1 3^6)"`` -> (18, {(3, 6), (6, 1)}); ``"L9"`` -> (9, None)."""
    m = _NAME.match(re.sub(r"\s+", " ", name.strip()).upper())
    if not m:
        return None
    if m.group(2) is None:
        return int(m.group(1)), None
    terms = re.findall(r"(\d+)\^(\d+)", m.group(2))
    if not terms or len(terms) != len(m.group(2).split()):
        return None
    return int(m.group(1)), frozenset((int(s), int(n)) for s, n in terms)


def resolve(name: str) -> str:
    """The standard name the array ``name`` means (``"l18( 6^1 3^6 )"`` -> ``"L18(3^6 6^1)"``),
    from :data:`LEVELS`; no array is built.

    The order of the level terms and spaces do not matter; a bare ``"L9"`` works when only one
    array has that many runs.  A ``ValueError`` names the known arrays.
    """
    parsed = _parse(str(name))
    matches = []
    if parsed is not None:
        runs, terms = parsed
        for standard, levels in LEVELS.items():
            mix = frozenset(Counter(levels).items())
            if _runs(standard) == runs and (terms is None or terms == mix):
                matches.append(standard)
    if len(matches) == 1:
        return matches[0]
    if len(matches) > 1:
        raise ValueError(f"orthogonal array {name!r} is ambiguous ({', '.join(matches)})")
    raise ValueError(f"unknown orthogonal array {name!r} (known: {', '.join(names())})")


def _runs(standard: str) -> int:
    return int(standard[1 : standard.index("(")])


def assign(array: Any, level_counts: Sequence[int]) -> list[int] | None:
    """Zero-based columns of ``array`` (or of its standard name: then no array is built) for
    factors with these level counts, or None if they do not fit.

    Factors take, in order, the first free column with exactly their number of levels (for the
    paper's five 4-level factors in L16(4^5) this is columns 0-4, the layout of its Table 3).
    """
    levels = LEVELS[array] if isinstance(array, str) else array.levels
    free = list(range(len(levels)))
    columns: list[int] = []
    for n in level_counts:
        col = next((c for c in free if levels[c] == n), None)
        if col is None:
            return None
        free.remove(col)
        columns.append(col)
    return columns


def smallest_fitting_name(level_counts: Sequence[int]) -> str:
    """The standard name of the smallest offered array that fits (see :func:`smallest_fitting`)."""
    for name in LEVELS:
        if assign(name, level_counts) is not None:
            return name
    asked = ", ".join(f"{n} at {s} levels" for s, n in sorted(Counter(level_counts).items()))
    raise ValueError(
        f"no standard orthogonal array fits {len(level_counts)} factors ({asked}); "
        f"known: {', '.join(names())}"
    )
