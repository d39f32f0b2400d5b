"""Range analysis, ANOVA and the selection of the factors to identify (both modes).

:func:`analyse` ranks the factors of one design (simulated or from a table) by the range R of
the level means of every response; :func:`select_factors` takes the top ``select`` of the
``rank_by`` ranking, :func:`effect_check` says whether any R stands out of the response's
spread at all, and :func:`analyse_table` runs the lot on a table of measured responses.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from hydrocli.doe import analysis, arrays
from hydrocli.doe import responses as simulation
from hydrocli.errors import HydroWarning, InputError
from hydrocli.outputs import check, collect_warnings
from hydrocli.plant.params import PARAMETERS
from hydrocli.stages.base import Dataset, StageOutput
from hydrocli.stages.orthogonal.params import GAIN_GROUP, UNITS, Params

__all__ = [
    "analyse",
    "analyse_table",
    "conclude",
    "effect_check",
    "selection_key",
    "select_factors",
    "design_datasets",
]


# --------------------------------------------------------------------------- analysis
def analyse(
    levels: np.ndarray,
    values: dict[str, np.ndarray],
    names: list[str],
    params: Params,
    dof_total: int,
    X: np.ndarray,
    orthogonal: bool = True,
) -> tuple[dict[str, Dataset], dict[str, Any]]:
    """Range analysis and ANOVA of every response (``values``: NaN where a run has none); the
    ranking and selection by ``rank_by``.

    ``levels`` are ``(runs, factors)`` zero-based, ``X`` the factor values (SI) for the best
    level's value; ANOVA is skipped when the design is not ``orthogonal``.  Returns the datasets
    ``range/<response>/...`` and ``anova/<response>/...`` and the results (``rank_by, goal,
    ranking, selected, responses``, and ``not_selected_confounded`` when a gain-only factor was
    passed over).
    """
    ds: dict[str, Dataset] = {}
    per: dict[str, Any] = {}
    nlev = [int(levels[:, j].max()) + 1 for j in range(len(names))]
    for resp, y in values.items():
        per[resp] = _response(levels, y, resp, names, nlev, params, dof_total, X, orthogonal, ds)
    rank_by = params.rank_by if params.rank_by in values else next(iter(values))
    ranking = per[rank_by]["ranking"]
    selected, skipped = select_factors(ranking, params.select, params.distinct)
    missing: dict[int, list[str]] = {}
    for r, y in values.items():
        if per[r]["n_valid"] < len(y):
            missing.setdefault(len(y) - per[r]["n_valid"], []).append(r)
    for n, rs in sorted(missing.items()):
        warnings.warn(
            f"{', '.join(rs)}: {n} of {len(levels)} runs without a value; level means average "
            "the remaining runs, so the design is no longer balanced for them",
            HydroWarning,
            stacklevel=2,
        )
    res = {
        "rank_by": rank_by,
        "goal": params.goal,
        "ranking": ranking,
        "selected": selected,
        "responses": per,
    }
    if skipped:
        res["not_selected_confounded"] = skipped
    return ds, res


def _response(
    levels: np.ndarray,
    y: np.ndarray,
    resp: str,
    names: list[str],
    nlev: list[int],
    params: Params,
    dof_total: int,
    X: np.ndarray,
    orthogonal: bool,
    ds: dict[str, Dataset],
) -> dict[str, Any]:
    """Range analysis (and ANOVA) of one response: its datasets into ``ds``, its results."""
    ra = analysis.range_analysis(levels, y, names, params.goal)
    unit = simulation.RESPONSES.get(resp, "")
    ds[f"range/{resp}/K"] = Dataset(ra.K, unit, "K_mn: response summed over level n")
    ds[f"range/{resp}/k"] = Dataset(ra.k, unit, "k_mn: mean response at level n")
    ds[f"range/{resp}/n"] = Dataset(ra.n, "", "valid runs at each level")
    ds[f"range/{resp}/R"] = Dataset(ra.R, unit, "R_m = max_n k_mn - min_n k_mn")
    ds[f"range/{resp}/best"] = Dataset(ra.best, "", f"best level (1-based, {params.goal})")
    entry: dict[str, Any] = {
        "unit": unit,
        "n_valid": int(np.isfinite(y).sum()),
        "K": {f: _nums(ra.K[j, : nlev[j]]) for j, f in enumerate(names)},
        "k": {f: _nums(ra.k[j, : nlev[j]]) for j, f in enumerate(names)},
        "R": {f: _num(ra.R[j]) for j, f in enumerate(names)},
        "best_level": {f: int(ra.best[j]) for j, f in enumerate(names)},
        "best_value": {f: _best_value(X, levels, j, int(ra.best[j])) for j, f in enumerate(names)},
        "ranking": ra.ranking,
    }
    entry["anova"] = (
        _anova(levels, y, names, params, dof_total, resp, ds)
        if orthogonal
        else {"skipped": "the design is not orthogonal"}
    )
    return entry


def select_factors(
    ranking: list[str], n: int, distinct: bool = True
) -> tuple[list[str], list[str]]:
    """The top ``n`` of ``ranking`` (most influential first), and those passed over as confounded.

    With ``distinct``, any gain-only parameter after the first is skipped (they are confounded
    in Eq. 12, so identifying two of them is ill-posed).
    """
    selected: list[str] = []
    skipped: list[str] = []
    for f in ranking:
        if len(selected) == n:
            break
        if distinct and f in GAIN_GROUP and any(s in GAIN_GROUP for s in selected):
            skipped.append(f)
            continue
        selected.append(f)
    return selected, skipped


def _best_value(X: np.ndarray, levels: np.ndarray, j: int, best: int) -> float | None:

    rows = np.nonzero(levels[:, j] == best - 1)[0]
    return _num(X[rows[0], j]) if best > 0 and rows.size else None


def _anova(
    levels: np.ndarray,
    y: np.ndarray,
    names: list[str],
    params: Params,
    dof_total: int,
    resp: str,
    ds: dict[str, Dataset],
) -> dict[str, Any]:

    if not np.isfinite(y).all():
        return {"skipped": f"{int((~np.isfinite(y)).sum())} run(s) without a value"}
    pool = params.pool
    if isinstance(pool, list):
        pool = [p for p in pool if p in names]
    try:
        an = analysis.anova(levels, y, names, dof_total=dof_total, pool=pool)
    except ValueError as exc:
        return {"skipped": str(exc)}
    columns = (
        ("SS", an.SS, ""),
        ("dof", an.dof, ""),
        ("MS", an.MS, ""),
        ("F", an.F, ""),
        ("p", an.p, ""),
        ("contribution", an.contribution, "%"),
    )
    for key, arr, unit in columns:
        ds[f"anova/{resp}/{key}"] = Dataset(arr, unit, f"ANOVA {key} per factor (NaN = pooled)")
    ds[f"anova/{resp}/pooled"] = Dataset(
        np.array([f in an.pooled for f in names]), "", "factor pooled into the error term"
    )
    return {
        "pooled": an.pooled,
        "dof_error": an.dof_error,
        "SS_error": an.SS_error,
        "SS_total": an.SS_total,
        "SS": dict(zip(names, _nums(an.SS), strict=True)),
        "F": dict(zip(names, _nums(an.F), strict=True)),
        "p": dict(zip(names, _nums(an.p), strict=True)),
        "contribution": dict(zip(names, _nums(an.contribution), strict=True)),
    }


def _num(x: Any) -> float | None:
    """JSON-safe float (NaN -> None)."""
    x = float(x)
    return x if math.isfinite(x) else None


def _nums(a: Any) -> list[float | None]:

    return [_num(v) for v in np.asarray(a, dtype=float).ravel()]


def design_datasets(
    names: list[str], levels: np.ndarray, X: np.ndarray, table: np.ndarray | None
) -> dict[str, Dataset]:
    """The design as datasets: factor names, levels (1-based), values per run (SI), the array."""
    ds = {
        "design/factors": Dataset(np.array(names), "", "factor names (columns of levels/values)"),
        "design/levels": Dataset(levels + 1, "", "level of each factor in each run (1-based)"),
    }
    if table is not None:
        ds["design/array"] = Dataset(table + 1, "", "the full orthogonal array (1-based)")
    for j, f in enumerate(names):
        ds[f"design/values/{f}"] = Dataset(X[:, j], UNITS.get(f, ""), f"value of {f} per run")
    return ds


# --------------------------------------------------------------------------- conclusion
def selection_key(selection: Sequence[str], distinct: bool = True) -> frozenset[str]:
    """What two selections must share to be the same choice of parameters to identify.

    With ``distinct``, any one gain-only parameter (:data:`GAIN_GROUP`) stands for the others
    (they enter Eq. 12 only through the DC gain, so identifying K_q or K_ce is the same model).
    """
    return frozenset("gain" if distinct and n in GAIN_GROUP else n for n in selection)


def effect_check(
    res: dict[str, Any], y: np.ndarray, min_effect: float, min_spread: float = 1e-3
) -> dict[str, Any]:
    """Check ``ranking_effect``: does any factor's range R stand out of the ranking response's
    spread ``y`` over the runs (largest R >= ``min_effect`` x (max y - min y))?

    Its value is 0 [% of the spread] when the response does not vary: a spread below
    ``min_spread`` of its largest magnitude, or fewer than two runs with a value.
    """
    resp = res["rank_by"]
    finite = y[np.isfinite(y)]
    R = [v for v in res["responses"][resp]["R"].values() if v is not None]
    spread = float(np.ptp(finite)) if finite.size >= 2 else 0.0
    flat = finite.size < 2 or spread <= min_spread * float(np.max(np.abs(finite)))
    ratio = 0.0 if flat or not R else 100.0 * max(R) / spread
    unit = res["responses"][resp]["unit"]
    what = (
        f"{resp} does not vary over the {finite.size} runs with a value (spread "
        f"{spread:.3g} {unit}, below {100 * min_spread:g} % of its largest magnitude)"
        if flat
        else f"largest R of {resp} is {max(R):.4g} {unit} = {ratio:.1f} % of its spread "
        f"{spread:.4g} {unit} over the runs"
    )
    verdict = "at least" if ratio >= 100 * min_effect else "below"
    return check(
        "ranking_effect",
        ratio,
        100.0 * min_effect,
        "%",
        ">=",
        f"{what} ({verdict} the {100 * min_effect:g} % threshold)",
    )


def conclude(res: dict[str, Any], params: Params, sensitivity: list[str] | None) -> None:
    """Set ``conclusion``, ``selected``, ``selection_source`` and ``checks_failed`` in ``res``.

    The test concludes when its ``ranking_effect`` and ``ranking_robust`` checks pass (those
    listed); otherwise ``selected`` becomes the fallback: the manifest's ``fallback`` names,
    or the top of the local-sensitivity ranking (``sensitivity``), or, for a table, which has
    no model to differentiate, the range selection itself, marked as a fallback.
    """
    res["checks_failed"] = [c["name"] for c in res["checks"] if not c["passed"]]
    decisive = {"ranking_effect", "ranking_robust"}
    failed = [c for c in res["checks"] if c["name"] in decisive and not c["passed"]]
    if not failed:
        res["conclusion"] = "ranked"
        res["selection_source"] = "range"
        return
    res["conclusion"] = "no conclusion"
    res["conclusion_reason"] = "; ".join(c["message"] for c in failed)
    res["selected_by_range"] = list(res["selected"])
    if isinstance(params.fallback, list):
        res["selected"] = list(params.fallback)
        rule = "the manifest's stages.orthogonal.fallback"
    elif sensitivity is not None:
        res["selected"] = select_factors(sensitivity, params.select, params.distinct)[0]
        rule = f"the largest local sensitivities |d {res['rank_by']} / d ln p| at nominal"
    else:
        rule = "the range selection, unconfirmed (a measured table has no model to take local "
        rule += "sensitivities from)"
    res["selection_source"] = "fallback"
    res["fallback_rule"] = rule


# --------------------------------------------------------------------------- from a table
_IGNORED = {"run", "runs", "serial", "serial_number", "no", "index", "trial"}


def _table_columns(
    df: pd.DataFrame, factors: Sequence[str] | None, responses: Sequence[str] | None
) -> tuple[list[str], list[str]]:
    """The table's factor columns (named after model parameters) and numeric responses."""
    cols = [str(c) for c in df.columns]
    factors = list(factors) if factors else [c for c in cols if c in PARAMETERS]
    if not factors:
        raise InputError(
            f"no factor columns in the table (columns: {', '.join(cols)}); name them after "
            f"linear-model parameters ({', '.join(PARAMETERS)})"
        )
    resp = (
        list(responses)
        if responses
        else [
            c
            for c in cols
            if c not in factors
            and c.lower() not in _IGNORED
            and pd.api.types.is_numeric_dtype(df[c])
        ]
    )
    if not resp:
        raise InputError("no response columns in the table (numeric columns besides factors)")
    for c in [*factors, *resp]:
        if c not in cols:
            raise InputError(f"column {c!r} is not in the table (columns: {', '.join(cols)})")
        if not pd.api.types.is_numeric_dtype(df[c]):
            raise InputError(f"column {c!r} must be numeric")
    return factors, resp


def analyse_table(
    df: Any,
    params: Params | None = None,
    responses: Sequence[str] | None = None,
    factors: Sequence[str] | None = None,
) -> StageOutput:
    """Range analysis and ANOVA of a table (a pandas DataFrame, one row per run) of levels
    (or values) and measured responses.

    A factor column's distinct values, sorted, are its levels; ``factors`` default to the
    columns named after linear-model parameters, ``responses`` to every other numeric column
    (but ``run``).  What weakens the analysis is in ``results["warnings"]`` also outside the
    runner (the CLI's ``--from-table``).  An :class:`~hydrocli.errors.InputError` when no
    factor or response column is found, or a named column is missing or not numeric.
    """
    with collect_warnings() as found:
        out = _analyse_table(df, params or Params(), responses, factors)
    out.results["warnings"] = found
    return out


def _analyse_table(
    df: Any, params: Params, responses: Sequence[str] | None, factors: Sequence[str] | None
) -> StageOutput:
    """:func:`analyse_table`, its problems emitted as :class:`~hydrocli.errors.HydroWarning`."""
    factors, resp = _table_columns(df, factors, responses)
    X = df[factors].to_numpy(dtype=float)
    if not np.isfinite(X).all():
        raise InputError("factor columns must have a value in every row")
    levels = np.column_stack(
        [np.unique(X[:, j], return_inverse=True)[1] for j in range(len(factors))]
    ).astype(np.int64)
    values = {r: df[r].to_numpy(dtype=float) for r in resp}
    datasets = design_datasets(factors, levels, X, None)
    for r, y in values.items():
        datasets[f"runs/{r}"] = Dataset(y, "", f"measured {r} of each run")
    balanced = arrays.is_orthogonal(levels)
    ana, res = analyse(levels, values, factors, params, len(df) - 1, X, balanced)
    datasets.update(ana)
    if not balanced:
        warnings.warn(
            "the table's design is not orthogonal (some column pair is not "
            "balanced): the factor effects are partly confounded",
            HydroWarning,
            stacklevel=2,
        )
    effect = effect_check(res, values[res["rank_by"]], params.min_effect, params.min_spread)
    res["checks"] = [effect]
    res["robustness"] = {"skipped": "a measured table: no other column assignment was run"}
    conclude(res, params, None)
    res.update(
        {
            "mode": "table",
            "runs": len(df),
            "orthogonal": balanced,
            "factors": {
                f: {"levels": sorted(set(X[:, j].tolist()))} for j, f in enumerate(factors)
            },
        }
    )
    return StageOutput(datasets, res)
