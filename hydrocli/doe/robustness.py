"""How much a range-analysis ranking owes to the array layout.

An orthogonal array fixes which columns the factors sit in; a different (equally valid)
assignment of factors to columns gives a different set of runs and, when interactions or
curvature matter, a different ranking.  :func:`assignments` lists the factor-to-column
assignments of an array (all of them, or a seeded subset), :func:`union_rows` the distinct
level combinations they need (so each is simulated once), and :func:`ranking_robustness`
repeats the range analysis under every assignment and counts how often the selection is the
same as the one of the design actually used.
"""

from __future__ import annotations

import itertools
import math
from collections import Counter
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from hydrocli.doe.analysis import range_analysis
from hydrocli.doe.arrays import Array

__all__ = ["Robustness", "assignments", "count_assignments", "union_rows", "ranking_robustness"]


def _groups(array: Array, level_counts: Sequence[int]) -> dict[int, tuple[list[int], list[int]]]:
    """Level count -> (factor indices with it, array columns with it)."""
    cols = array.levels
    return {
        s: (
            [j for j, c in enumerate(level_counts) if c == s],
            [i for i, c in enumerate(cols) if c == s],
        )
        for s in sorted(set(level_counts))
    }


def count_assignments(array: Array, level_counts: Sequence[int]) -> int:
    """Number of injective factor -> column maps that respect the level counts (0: none fits)."""
    n = 1
    for factors, columns in _groups(array, level_counts).values():
        if len(columns) < len(factors):
            return 0
        n *= math.perm(len(columns), len(factors))
    return n


def assignments(
    array: Array,
    level_counts: Sequence[int],
    first: Sequence[int],
    limit: int,
    rng: np.random.Generator,
) -> list[list[int]]:
    """Factor -> column assignments of ``array`` (zero-based columns): all of them, or ``first``
    (the one used, always first) and ``limit - 1`` distinct others drawn with the caller's
    seeded ``rng``.
    """
    groups = _groups(array, level_counts)
    total = count_assignments(array, level_counts)
    out = [list(first)]
    seen = {tuple(first)}
    if total <= limit:
        per_group = [
            [dict(zip(f, p, strict=True)) for p in itertools.permutations(c, len(f))]
            for f, c in groups.values()
        ]
        for combo in itertools.product(*per_group):
            cols = _join(combo, len(level_counts))
            if tuple(cols) not in seen:
                seen.add(tuple(cols))
                out.append(cols)
        return out
    while len(out) < limit:
        drawn = [
            dict(zip(f, rng.permutation(c)[: len(f)].tolist(), strict=True))
            for f, c in groups.values()
        ]
        cols = _join(drawn, len(level_counts))
        if tuple(cols) not in seen:
            seen.add(tuple(cols))
            out.append(cols)
    return out


def _join(parts: Sequence[Mapping[int, int]], n: int) -> list[int]:
    merged: dict[int, int] = {}
    for p in parts:
        merged.update(p)
    return [int(merged[j]) for j in range(n)]


def union_rows(table: np.ndarray, columns: Sequence[Sequence[int]]) -> np.ndarray:
    """The ``(distinct rows, factors)`` zero-based level combinations the designs ``table[:, cols]``
    need, in first-seen order.
    """
    seen: dict[tuple[int, ...], None] = {}
    for cols in columns:
        for row in table[:, list(cols)]:
            seen.setdefault(tuple(int(v) for v in row), None)
    return np.array(list(seen), dtype=np.int64).reshape(len(seen), len(columns[0]))


@dataclass(frozen=True)
class Robustness:
    """The range analysis repeated under other factor -> column assignments.

    Attributes
    ----------
    assignments : int
        Number of assignments analysed (the one used included).
    same : float
        Fraction of them whose selection equals the one of the design used.
    in_selection : dict of str to float
        Per factor, the fraction of assignments that select it.
    first : dict of str to float
        Per factor, the fraction of assignments that rank it first.
    selections : dict of str to int
        Each distinct selection (names joined by ``+``) -> how many assignments gave it.
    """

    assignments: int
    same: float
    in_selection: dict[str, float]
    first: dict[str, float]
    selections: dict[str, int]


def ranking_robustness(
    table: np.ndarray,
    columns: Sequence[Sequence[int]],
    response: Callable[[tuple[int, ...]], float],
    factors: Sequence[str],
    goal: str,
    select: Callable[[list[str]], Sequence[str]],
    key: Callable[[Sequence[str]], Hashable] = lambda s: frozenset(s),
) -> Robustness:
    """Range analysis of every assignment in ``columns`` (the first: the design used) and how
    often its selection matches the first one's.

    ``response`` maps a level combination (tuple of zero-based levels, factor order) to its
    value; ``select`` a ranking to the selected factors; ``key`` a selection to what two
    selections must share to count as the same (default: the set of names).
    """
    names = list(factors)
    chosen: list[Sequence[str]] = []
    firsts: list[str] = []
    for cols in columns:
        lv = table[:, list(cols)]
        y = np.array([response(tuple(int(v) for v in row)) for row in lv])
        ranking = range_analysis(lv, y, names, goal).ranking
        chosen.append(list(select(ranking)))
        firsts.append(ranking[0])
    ref = key(chosen[0])
    n = len(chosen)
    counts = Counter("+".join(s) for s in chosen)
    return Robustness(
        assignments=n,
        same=sum(key(s) == ref for s in chosen) / n,
        in_selection={f: sum(f in s for s in chosen) / n for f in names},
        first={f: firsts.count(f) / n for f in names},
        selections=dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))),
    )
