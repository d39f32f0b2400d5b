"""Orthogonal test: which model parameters move the closed-loop response most.

Each factor is a parameter of the linear model (:data:`hydrocli.plant.linear.PARAMETERS`) with
a list of levels.  Levels are given either as absolute values with units
(``levels: ["214 rad/s", "244 rad/s", ...]``) or as multipliers of the bench's nominal value
(``scale: [0.7, 1.0, 1.3, 1.6]``; the nominal model is the bench's physics linearised at the
relief pressure).  Every row of the orthogonal array is one model; its closed-loop step response
with the manifest's PID gives overshoot, rise time, settling time (2 %), peak and IAE.  The range
analysis (K, k, R) and ANOVA per response rank the factors; the top ``select`` of the
``rank_by`` response go to ``results["selected"]`` for the identification stage.

With ``--from-table runs.csv`` the same analysis runs on a table of levels (or values) and
measured responses instead of simulations (:func:`analyse_table`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import partial
from typing import Any, Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator, model_validator

from hydrocli.doe import analysis, arrays, present
from hydrocli.doe import responses as simulation
from hydrocli.errors import InputError
from hydrocli.manifest import StageConfig, Strict
from hydrocli.plant.linear import PARAMETERS, LinearModel, from_physical
from hydrocli.stages.base import Dataset, StageContext, StageOutput
from hydrocli.stages.physics import plant_params
from hydrocli.units import Duration, Voltage, to_si

__all__ = [
    "REQUIRES",
    "Factor",
    "Params",
    "design",
    "level_values",
    "run",
    "select_factors",
    "analyse_table",
    "figures",
]

REQUIRES: tuple[str, ...] = ()

#: SI unit of each linear-model parameter (x_v is normalised, so K_sv is 1/A, K_q m^3/s).
UNITS = {
    "K_a": "A/V",
    "K_sv": "1/A",
    "K_q": "m^3/s",
    "K_ce": "m^3/s/Pa",
    "A_p": "m^2",
    "K_fF": "V/N",
    "omega_m": "rad/s",
    "omega_r": "rad/s",
    "omega_h": "rad/s",
    "xi_h": "",
    "xi_m": "",
}

#: Parameters that enter Eq. 12 only through the DC gain K_a K_sv K_q / K_ce A_p K_fF: from
#: a response at most one of them can be identified (the others are confounded with it).
GAIN_GROUP = ("K_a", "K_sv", "K_q", "K_ce", "A_p", "K_fF")

#: Default factors: five parameters of Eq. 12 at four levels, as multiples of the bench's
#: nominal (linearised) model.
DEFAULT_FACTORS = ("K_sv", "K_q", "K_ce", "omega_r", "omega_h")
DEFAULT_SCALE = (0.7, 0.9, 1.1, 1.3)


def _default_factors() -> dict[str, Any]:
    """Every default factor at :data:`DEFAULT_SCALE` times its nominal value."""
    return {name: Factor(scale=list(DEFAULT_SCALE)) for name in DEFAULT_FACTORS}


class Factor(Strict):
    """Levels of one factor: absolute values (``levels``) or multipliers (``scale``)."""

    levels: list[float | str] | None = Field(
        None, description="absolute level values, with units (e.g. '214 rad/s'); bare = SI"
    )
    scale: list[float] | None = Field(
        None, description="levels as multiples of the nominal model's value"
    )

    @model_validator(mode="after")
    def _one_kind(self) -> Factor:
        given = [k for k in ("levels", "scale") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of 'levels' (absolute) or 'scale' (x nominal)")
        values = getattr(self, given[0])
        if len(values) < 2:
            raise ValueError(f"'{given[0]}' needs at least 2 levels, got {len(values)}")
        if self.scale is not None:
            _check_positive("scale", self.scale)
        return self

    @property
    def count(self) -> int:
        """Number of levels of the factor."""
        return len(self.levels if self.levels is not None else self.scale or [])


def _check_positive(what: str, values: Sequence[float]) -> None:
    for i, v in enumerate(values, 1):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{what} level {i} must be a positive number, got {v!r}")
    if len(set(values)) != len(values):
        raise ValueError(f"{what} levels must be distinct, got {list(values)}")


class Params(StageConfig):
    """Manifest keys of the ``orthogonal`` stage."""

    factors: dict[str, Factor] = Field(
        default_factory=_default_factors,
        description="linear-model parameter -> its levels (column order = factor order)",
    )
    array: str = Field(
        "auto",
        validate_default=True,
        description="orthogonal array, e.g. 'L16(4^5)', or 'auto' for the smallest that fits",
    )
    response: Literal["closed_loop_step"] = Field(
        "closed_loop_step", description="what each run simulates (the manifest's PID loop)"
    )
    amplitude: Voltage = Field(1.0, description="reference step, sensor volts (1 V = 1 kN)")
    duration: Duration = Field(2.0, description="simulated time per run")
    rank_by: Literal["overshoot", "rise_time", "settling_time", "peak", "iae"] = Field(
        "overshoot", description="response whose range R ranks the factors"
    )
    goal: Literal["min", "max"] = Field("min", description="best level: lowest or highest mean")
    select: int = Field(2, ge=1, description="how many top-ranked factors to identify")
    distinct: bool = Field(
        True, description="select at most one of the gain-only parameters (K_sv, K_q, K_ce, ...)"
    )
    pool: Literal["auto"] | int | list[str] = Field(
        "auto", description="ANOVA pooling: 'auto', a number of weakest factors, or names"
    )

    @field_validator("factors", mode="before")
    @classmethod
    def _lists_are_levels(cls, v: Any) -> Any:
        if isinstance(v, dict):
            return {k: ({"levels": x} if isinstance(x, list) else x) for k, x in v.items()}
        return v

    @field_validator("factors")
    @classmethod
    def _known_and_si(cls, v: dict[str, Factor]) -> dict[str, Factor]:
        if not v:
            raise ValueError("give at least one factor")
        out = {}
        for name, f in v.items():
            if name not in PARAMETERS:
                known = ", ".join(PARAMETERS)
                raise ValueError(f"factor {name!r} is not a linear-model parameter ({known})")
            if f.levels is None:
                out[name] = f
                continue
            unit = UNITS[name] or "dimensionless"
            try:
                si = [to_si(x, unit) for x in f.levels]
                _check_positive("", si)
            except ValueError as exc:
                raise ValueError(f"factor {name!r}: {str(exc).strip()}") from None
            out[name] = Factor(levels=list[float | str](si))
        return out

    @field_validator("array")
    @classmethod
    def _array_fits(cls, v: str, info: ValidationInfo) -> str:
        factors = info.data.get("factors")
        if not factors:
            return v
        counts = [f.count for f in factors.values()]
        if v.strip().lower() == "auto":
            arrays.smallest_fitting(counts)
            return "auto"
        arr = arrays.get(v)
        if arrays.assign(arr, counts) is None:
            have = ", ".join(str(n) for n in arr.levels)
            need = ", ".join(f"{k}: {f.count}" for k, f in factors.items())
            raise ValueError(
                f"{arr.name} has no room for these factors (levels {need}; its columns have "
                f"{have} levels); change the level counts or use 'auto'"
            )
        return arr.name

    @field_validator("select")
    @classmethod
    def _select_fits(cls, v: int, info: ValidationInfo) -> int:
        factors = info.data.get("factors")
        if factors and v > len(factors):
            raise ValueError(f"select={v} exceeds the {len(factors)} factors")
        return v

    @field_validator("pool")
    @classmethod
    def _pool_known(cls, v: Any, info: ValidationInfo) -> Any:
        factors = info.data.get("factors")
        if factors and isinstance(v, list):
            bad = [f for f in v if f not in factors]
            if bad:
                raise ValueError(f"cannot pool {bad}: not factors ({', '.join(factors)})")
            if len(set(v)) >= len(factors):
                raise ValueError("cannot pool every factor")
        if factors and isinstance(v, int) and not 0 <= v < len(factors):
            raise ValueError(f"pool must be between 0 and {len(factors) - 1}, got {v}")
        return v


# --------------------------------------------------------------------------- design
def design(params: Params) -> tuple[arrays.Array, list[int], np.ndarray]:
    """The array, the column of each factor, and the (runs, factors) zero-based levels.

    Parameters
    ----------
    params : Params
        The stage's manifest keys (``factors`` and ``array``).

    Returns
    -------
    array : hydrocli.doe.arrays.Array
        The orthogonal array used (``auto``: the smallest that fits the factors' level counts).
    columns : list of int
        Zero-based array column of each factor, in the order of ``params.factors``.
    levels : numpy.ndarray
        ``(runs, factors)`` zero-based level indices.
    """
    counts = [f.count for f in params.factors.values()]
    arr = arrays.smallest_fitting(counts) if params.array == "auto" else arrays.get(params.array)
    columns = arrays.assign(arr, counts)
    assert columns is not None  # checked by the Params validator
    return arr, columns, arr.table[:, columns]


def level_values(params: Params, nominal: LinearModel) -> dict[str, list[float]]:
    """SI value of each level of each factor.

    Parameters
    ----------
    params : Params
        The stage's manifest keys; a factor gives absolute ``levels`` or ``scale`` multipliers.
    nominal : hydrocli.plant.linear.LinearModel
        The nominal model whose values ``scale`` multiplies.

    Returns
    -------
    dict of str to list of float
        Factor name -> its level values, in the parameter's SI unit (see ``UNITS``).
    """
    base = nominal.as_dict()
    return {
        name: [float(v) for v in f.levels]
        if f.levels is not None
        else [s * base[name] for s in f.scale or []]
        for name, f in params.factors.items()
    }


def run(params: Params, ctx: StageContext) -> StageOutput:
    """Simulate every row of the array and analyse the responses (or analyse a given table).

    Parameters
    ----------
    params : Params
        The stage's manifest keys.
    ctx : hydrocli.stages.base.StageContext
        Bench and controller give the nominal model and the loop; ``ctx.executor`` runs the
        rows; ``ctx.from_table`` may hold a table of measured responses to analyse instead.

    Returns
    -------
    hydrocli.stages.base.StageOutput
        The design, each run's step response (``step/...``: time [s], force [N]), the
        responses (overshoot [%], rise/settling time [s], ...), range analysis and ANOVA;
        ``results`` with the ranking and the selected factors.

    Raises
    ------
    hydrocli.errors.InputError
        If a table given in ``from_table`` has no factor or response column.
    """
    if ctx.from_table is not None:
        return analyse_table(ctx.from_table, params)
    nominal = from_physical(plant_params(ctx.bench, ctx.inputs))
    arr, columns, levels = design(params)
    names = list(params.factors)
    values = level_values(params, nominal)
    X = np.array([[values[f][lv] for f, lv in zip(names, row, strict=True)] for row in levels])
    models = [nominal.with_(**dict(zip(names, map(float, row), strict=True))) for row in X]
    batch = partial(
        simulation.simulate,
        controller=ctx.controller,
        amplitude=params.amplitude,
        duration=params.duration,
    )
    with ctx.progress("orthogonal runs", len(models)) as task:
        parts = ctx.executor.map_batches(batch, models, progress=task)
    sim = simulation.concat(parts)
    datasets = _design_datasets(names, levels, X, arr.table)
    datasets.update(_run_datasets(sim, params.amplitude))
    ana, res = _analyse(levels, sim.values, names, params, len(models) - 1, X)
    datasets.update(ana)
    res.update(
        {
            "array": arr.name,
            "runs": len(models),
            "mode": "simulated",
            "factors": {
                f: {
                    "column": c + 1,
                    "levels": values[f],
                    "unit": UNITS[f],
                    "given_as": "levels" if params.factors[f].levels is not None else "scale",
                    "nominal": nominal.as_dict()[f],
                }
                for f, c in zip(names, columns, strict=True)
            },
            "unassigned_columns": len(arr.levels) - len(columns),
            "flags": {
                k: [i + 1 for i, fl in enumerate(sim.flags) if fl & bit]
                for k, bit in simulation.FLAGS.items()
            },
        }
    )
    return StageOutput(datasets, res)


# --------------------------------------------------------------------------- analysis
def _analyse(
    levels: np.ndarray,
    values: dict[str, np.ndarray],
    names: list[str],
    params: Params,
    dof_total: int,
    X: np.ndarray,
    orthogonal: bool = True,
) -> tuple[dict[str, Dataset], dict[str, Any]]:
    """Range analysis and ANOVA of every response; ranking by ``params.rank_by``."""
    ds: dict[str, Dataset] = {}
    per: dict[str, Any] = {}
    nlev = [int(levels[:, j].max()) + 1 for j in range(len(names))]
    for resp, y in values.items():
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
            "best_value": {
                f: _best_value(X, levels, j, int(ra.best[j])) for j, f in enumerate(names)
            },
            "ranking": ra.ranking,
        }
        entry["anova"] = (
            _anova(levels, y, names, params, dof_total, resp, ds)
            if orthogonal
            else {"skipped": "the design is not orthogonal"}
        )
        per[resp] = entry
    rank_by = params.rank_by if params.rank_by in values else next(iter(values))
    ranking = per[rank_by]["ranking"]
    selected, skipped = select_factors(ranking, params.select, params.distinct)
    missing: dict[int, list[str]] = {}
    for r, y in values.items():
        if per[r]["n_valid"] < len(y):
            missing.setdefault(len(y) - per[r]["n_valid"], []).append(r)
    warnings = [
        f"{', '.join(rs)}: {n} of {len(levels)} runs without a value; level means average the "
        "remaining runs, so the design is no longer balanced for them"
        for n, rs in sorted(missing.items())
    ]
    res = {
        "rank_by": rank_by,
        "goal": params.goal,
        "ranking": ranking,
        "selected": selected,
        "responses": per,
        "warnings": warnings,
    }
    if skipped:
        res["not_selected_confounded"] = skipped
    return ds, res


def select_factors(
    ranking: list[str], n: int, distinct: bool = True
) -> tuple[list[str], list[str]]:
    """The top ``n`` of ``ranking``, optionally one gain-only parameter at most.

    With ``distinct``, any gain-only parameter after the first is skipped (they are confounded
    in Eq. 12, so identifying two of them is ill-posed).

    Parameters
    ----------
    ranking : list of str
        Factor names, most influential first.
    n : int
        Number of factors to select.
    distinct : bool, optional
        Skip gain-only parameters confounded with one already selected.

    Returns
    -------
    selected, skipped : list of str
        The chosen factors, and those passed over as confounded.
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


def _design_datasets(
    names: list[str], levels: np.ndarray, X: np.ndarray, table: np.ndarray | None
) -> dict[str, Dataset]:
    ds = {
        "design/factors": Dataset(np.array(names), "", "factor names (columns of levels/values)"),
        "design/levels": Dataset(levels + 1, "", "level of each factor in each run (1-based)"),
    }
    if table is not None:
        ds["design/array"] = Dataset(table + 1, "", "the full orthogonal array (1-based)")
    for j, f in enumerate(names):
        ds[f"design/values/{f}"] = Dataset(X[:, j], UNITS.get(f, ""), f"value of {f} per run")
    return ds


def _run_datasets(sim: simulation.Runs, amplitude: float) -> dict[str, Dataset]:
    ds = {
        f"runs/{k}": Dataset(v, simulation.RESPONSES[k], f"{k} of each run (NaN: undefined)")
        for k, v in sim.values.items()
    }
    ds["runs/flags"] = Dataset(sim.flags, "", "bit mask: 1 unstable, 2 not settled, 4 saturated")
    ds["runs/pole_radius"] = Dataset(sim.pole_radius, "", "largest |z| of the linear loop")
    ds["step/t"] = Dataset(sim.t, "s", "time axis of the step responses")
    ds["step/y"] = Dataset(sim.y, "V", "sensor output per run (rows) for the reference step")
    ds["step/u"] = Dataset(sim.u, "V", "controller output per run")
    ds["step/r"] = Dataset(float(amplitude), "V", "reference step")
    return ds


# --------------------------------------------------------------------------- from a table
_IGNORED = {"run", "runs", "serial", "serial_number", "no", "index", "trial"}


def analyse_table(
    df: Any,
    params: Params | None = None,
    responses: Sequence[str] | None = None,
    factors: Sequence[str] | None = None,
) -> StageOutput:
    """Range analysis and ANOVA of a table of levels (or values) and measured responses.

    Parameters
    ----------
    df : pandas.DataFrame
        One row per run.  Factor columns hold levels (1, 2, ...) or the actual values; the
        distinct values of each column, sorted, are its levels.
    params : Params, optional
        ``rank_by``, ``goal``, ``select``, ``pool`` (defaults if not given).
    responses : sequence of str, optional
        Response columns; default every numeric column that is not a factor (and not ``run``).
    factors : sequence of str, optional
        Factor columns; default the columns named after linear-model parameters
        (``K_sv``, ``K_q``, ...).

    Returns
    -------
    StageOutput

    Raises
    ------
    InputError
        When no factor or response column is found, or a named column is missing or not
        numeric.
    """
    import pandas as pd

    params = params or Params()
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
    X = df[factors].to_numpy(dtype=float)
    if not np.isfinite(X).all():
        raise InputError("factor columns must have a value in every row")
    levels = np.column_stack(
        [np.unique(X[:, j], return_inverse=True)[1] for j in range(len(factors))]
    ).astype(np.int64)
    values = {r: df[r].to_numpy(dtype=float) for r in resp}
    datasets = _design_datasets(factors, levels, X, None)
    for r, y in values.items():
        datasets[f"runs/{r}"] = Dataset(y, "", f"measured {r} of each run")
    balanced = arrays.is_orthogonal(levels)
    ana, res = _analyse(levels, values, factors, params, len(df) - 1, X, balanced)
    datasets.update(ana)
    if not balanced:
        res["warnings"].append(
            "the table's design is not orthogonal (some column pair is not "
            "balanced): the factor effects are partly confounded"
        )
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


format_table = present.format_table
summary_markdown = present.summary_markdown


# --------------------------------------------------------------------------- figures
def figures(artefact: Any) -> dict[str, Any]:
    """Main-effects plot and, for simulated runs, all step responses overlaid.

    The main-effects plot shows the mean response per level, one panel per factor.

    Parameters
    ----------
    artefact : hydrocli.artefacts.Artefact
        The orthogonal stage's artefact.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        Figure name -> figure (force in N, time in s).
    """
    figs = {"main_effects": present.main_effects(artefact)}
    if "step/y" in artefact:
        figs["step_responses"] = present.step_responses(artefact)
    return figs
