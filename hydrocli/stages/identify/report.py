"""The identification's section of the report: the identified parameters, the fits by model
and window, and the estimates with their standard errors."""

from __future__ import annotations

from typing import Any

from hydrocli.rows import Row, StageReport, Table, fmt, lookup
from hydrocli.stages.orthogonal.params import UNITS as PARAMETER_UNITS

__all__ = ["REPORT", "fit"]


def _convention(r: dict) -> str:
    return str(r["initial"])


def fit(estimator: str, window: str) -> Any:
    """The fit [%] of ``estimator`` (``"final"``: the model used downstream) on ``window``,
    at the run's initial-state convention."""
    return lambda r: (
        r["fit_percent"][estimator if estimator != "final" else "oe_nls"][window][_convention(r)]
        if estimator != "final"
        else r["fit_percent_final"][window][_convention(r)]
    )


def fit_table(r: dict) -> Table | None:
    """Fit % of each model on each window."""
    fits = r.get("fit_percent")
    if not isinstance(fits, dict) or not fits:
        return None
    conv = _convention(r)
    windows = [
        w
        for w in ("raw_full", "raw_estimation", "raw_validation", "estimation", "validation")
        if any(w in (v or {}) for v in fits.values())
    ]
    rows = [
        [name] + [fmt(lookup(v, f"{w}.{conv}"), spec=".1f") for w in windows]
        for name, v in fits.items()
        if isinstance(v, dict)
    ]
    return Table(
        f"Fit % by model and window (initial state: {conv})",
        ["model"] + windows,
        rows,
        "raw_* = the raw pass (whole record, no preprocessing); "
        "estimation/validation = after preprocessing. "
        "fit = 100 (1 - |y - ŷ| / |y - mean y|).",
    )


def estimates_table(r: dict) -> Table | None:
    """Each estimator's parameters with units, relative standard errors and 95 % intervals."""
    est = r.get("estimators")
    if not isinstance(est, dict):
        return None
    rows = []
    for name, e in est.items():
        if not isinstance(e, dict):
            continue
        for par, value in (e.get("parameters") or {}).items():
            rel = lookup(e, f"relative_std_error.{par}")
            rows.append(
                [
                    name,
                    par,
                    fmt(value),
                    PARAMETER_UNITS.get(par, "") or "dimensionless",
                    fmt(rel, 100.0, ".2g", "%"),
                    fmt(lookup(e, f"ci95.{par}")),
                    fmt(e.get("converged")),
                    fmt(e.get("iterations")),
                ]
            )
    return (
        Table(
            "Estimates (standard errors and 95 % intervals)",
            [
                "estimator",
                "parameter",
                "value",
                "unit (SI)",
                "rel. std error",
                "95 % interval",
                "converged",
                "iterations",
            ],
            rows,
        )
        if rows
        else None
    )


def _not_evaluated(r: dict) -> str:
    items = r.get("checks_not_evaluated") or []
    return "; ".join(f"{c['name']}: {c['reason']}" for c in items) or "none"


def _confounded(r: dict) -> str:
    items = r.get("confounded") or []
    return (
        "; ".join(
            f"{c['fixed']} fixed at nominal {c['value']:.4g} (correlation with "
            f"{c['pair'][0]} {c['correlation']:+.4f})"
            for c in items
        )
        or "none"
    )


REPORT = StageReport(
    "Identification",
    rows=(
        Row("free", "identified parameters"),
        Row("parameters_source", "chosen by"),
        Row("parameters.K_q", "K_q", "m³/s", 1.0, ".4g"),
        Row("parameters.omega_r", "ω_r", "rad/s", 1.0, ".4g"),
        Row("model_source", "model used downstream"),
        Row("dc_gain", "DC gain", "V/V"),
        Row(fit("final", "estimation"), "fit, estimation window", "%", 1.0, ".1f"),
        Row(fit("final", "validation"), "fit, validation window", "%", 1.0, ".1f"),
        Row(fit("plain_tf", "validation"), "plain TF fit, validation window", "%", 1.0, ".1f"),
        Row("estimators.oe_nls.converged", "output-error fit converged"),
        Row(_confounded, "confounded parameters"),
        Row(_not_evaluated, "checks not evaluable"),
        Row("io", "input → output"),
        Row("warnings", "warnings"),
    ),
    tables=(fit_table, estimates_table),
)
