"""Factor-to-column assignments and the ranking's robustness under them."""

from __future__ import annotations

import itertools

import numpy as np

from hydrocli.doe import arrays
from hydrocli.doe import robustness as rb

L16 = arrays.get("L16(4^5)")
NAMES = ["a", "b", "c", "d", "e"]


def top2(ranking: list[str]) -> list[str]:
    return ranking[:2]


def test_every_assignment_of_l16_once_with_the_used_one_first():
    assert rb.count_assignments(L16, [4] * 5) == 120
    cols = rb.assignments(L16, [4] * 5, [0, 1, 2, 3, 4], 500, np.random.default_rng(0))
    assert len(cols) == 120 and cols[0] == [0, 1, 2, 3, 4]
    assert sorted(map(tuple, cols)) == sorted(itertools.permutations(range(5)))
    rows = rb.union_rows(L16.table, cols)
    expected = {tuple(r) for c in cols for r in L16.table[:, c]}
    assert {tuple(r) for r in rows} == expected and len(rows) == len(expected)


def test_a_seeded_subset_is_reproducible_and_respects_level_counts():
    arr = arrays.get("L18(2^1 3^7)")
    counts = [2, 3, 3, 3]
    assert rb.count_assignments(arr, counts) == 1 * 7 * 6 * 5
    first = arrays.assign(arr, counts)
    a = rb.assignments(arr, counts, first, 20, np.random.default_rng(5))
    b = rb.assignments(arr, counts, first, 20, np.random.default_rng(5))
    assert a == b and len(a) == 20 and len(set(map(tuple, a))) == 20 and a[0] == first
    assert all(arr.levels[c[0]] == 2 and {arr.levels[j] for j in c[1:]} == {3} for c in a)
    assert rb.count_assignments(arrays.get("L4(2^3)"), [3]) == 0


def test_additive_response_ranks_the_same_under_every_assignment():
    cols = rb.assignments(L16, [4] * 5, [0, 1, 2, 3, 4], 120, np.random.default_rng(0))
    rob = rb.ranking_robustness(
        L16.table, cols, lambda t: 3 * t[0] + 2 * t[1] + t[2], NAMES, "min", top2
    )
    assert rob.assignments == 120 and rob.same == 1.0
    assert rob.in_selection == {"a": 1.0, "b": 1.0, "c": 0.0, "d": 0.0, "e": 0.0}
    assert rob.first["a"] == 1.0


def test_interactions_make_the_ranking_depend_on_the_layout():
    # a pure three-factor interaction has no main effect; the array aliases it onto columns
    cols = rb.assignments(L16, [4] * 5, [0, 1, 2, 3, 4], 120, np.random.default_rng(0))

    def y(t):
        return (t[0] - 1.5) * (t[1] - 1.5) * (t[2] - 1.5) + 0.3 * t[3]

    rob = rb.ranking_robustness(L16.table, cols, y, NAMES, "min", top2)
    assert rob.same < 0.5 and len(rob.selections) > 3
    assert sum(rob.selections.values()) == 120
