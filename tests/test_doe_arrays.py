"""Orthogonal array catalogue: every shipped array is orthogonal; lookup and selection."""

from __future__ import annotations

import numpy as np
import pytest

from hydrocli.doe import arrays

REQUIRED = [
    "L4(2^3)",
    "L8(2^7)",
    "L9(3^4)",
    "L16(4^5)",
    "L16(2^15)",
    "L18(2^1 3^7)",
    "L25(5^6)",
    "L27(3^13)",
]


@pytest.mark.parametrize("name", arrays.names())
def test_every_shipped_array_is_orthogonal(name):
    arr = arrays.get(name)
    assert arrays.is_orthogonal(arr.table)
    # the name says what the columns hold
    assert arrays.standard_name(arr.runs, arr.levels) == name
    assert arr.table.min() == 0


def test_required_arrays_are_offered_with_their_shapes():
    shapes = {
        "L4(2^3)": (4, 3),
        "L8(2^7)": (8, 7),
        "L9(3^4)": (9, 4),
        "L16(4^5)": (16, 5),
        "L16(2^15)": (16, 15),
        "L18(2^1 3^7)": (18, 8),
        "L25(5^6)": (25, 6),
        "L27(3^13)": (27, 13),
    }
    for name in REQUIRED:
        assert arrays.get(name).table.shape == shapes[name]
    assert arrays.get("L18(2^1 3^7)").levels == (2,) + (3,) * 7


def test_is_orthogonal_detects_an_unbalanced_pair():
    t = np.array(arrays.get("L8(2^7)").table)
    assert arrays.is_orthogonal(t)
    t[0, 1] = 1 - t[0, 1]
    assert not arrays.is_orthogonal(t)


def test_lookup_ignores_case_spacing_and_term_order():
    assert arrays.get("l18( 6^1 3^6 )").name == "L18(3^6 6^1)"
    assert arrays.get("L9").name == "L9(3^4)"
    with pytest.raises(ValueError, match="ambiguous"):
        arrays.get("L16")
    with pytest.raises(ValueError, match="unknown orthogonal array"):
        arrays.get("L7(2^3)")


@pytest.mark.parametrize(
    ("counts", "expected"),
    [
        ([4] * 5, "L16(4^5)"),
        ([2] * 3, "L4(2^3)"),
        ([2] * 4, "L8(2^7)"),
        ([3] * 4, "L9(3^4)"),
        ([3] * 5, "L18(2^1 3^7)"),
        ([2] + [3] * 7, "L18(2^1 3^7)"),
        ([5] * 3, "L25(5^6)"),
        ([3] * 9, "L27(3^13)"),
        ([2] * 12, "L16(2^15)"),
    ],
)
def test_smallest_fitting_array(counts, expected):
    assert arrays.smallest_fitting(counts).name == expected


def test_no_array_fits_is_a_clear_error():
    with pytest.raises(ValueError, match="no standard orthogonal array fits"):
        arrays.smallest_fitting([7, 7])


def test_assign_uses_first_matching_columns():
    arr = arrays.get("L18(2^1 3^7)")
    assert arrays.assign(arr, [3, 2, 3]) == [1, 0, 2]
    assert arrays.assign(arrays.get("L9(3^4)"), [4]) is None


def test_the_static_level_table_is_the_catalogue_pydoe3_builds():
    """Names are resolved and designs fitted from arrays.LEVELS (no numpy, no pyDOE3): it must
    be exactly the arrays built from pyDOE3, in the same order."""
    built = arrays.catalogue()
    assert list(arrays.LEVELS) == list(built)
    for name, arr in built.items():
        assert arrays.LEVELS[name] == arr.levels, name
        assert arrays.resolve(name) == name


@pytest.mark.parametrize("counts", [[4] * 5, [2, 3, 3], [3] * 4, [5, 2], [2] * 12, [6, 3]])
def test_fitting_by_name_and_by_array_agree(counts):
    name = arrays.smallest_fitting_name(counts)
    assert arrays.smallest_fitting(counts).name == name
    assert arrays.assign(name, counts) == arrays.assign(arrays.get(name), counts)
