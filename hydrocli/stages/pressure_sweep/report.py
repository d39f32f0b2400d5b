"""The pressure sweep's section of the report: the supply pressure to set, why, and the
polynomial fits of the summed error it rests on."""

from __future__ import annotations

from hydrocli.rows import MPa, Row, StageReport, Table, fmt

__all__ = ["REPORT"]


def fits_table(r: dict) -> Table | None:
    """Each fit degree's minimum, R² and verdict against the data."""
    fits = r.get("fits")
    if not isinstance(fits, dict) or not fits:
        return None
    rows = [
        [
            str(deg),
            fmt(f.get("pressure"), MPa, ".3f", "MPa"),
            fmt(f.get("interior")),
            fmt(f.get("r2"), spec=".4f"),
            fmt(f.get("value")),
            fmt(f.get("minimum")),
        ]
        for deg, f in fits.items()
    ]
    verdict = r.get("optimum_verdict") or {}
    unit = (r.get("error_units") or {}).get(str(r.get("criterion", "")), "")
    return Table(
        "Polynomial fits of the summed error",
        [
            "degree",
            "fitted minimum",
            "interior",
            "R²",
            f"error at minimum [{unit}]" if unit else "error at minimum",
            "against the data",
        ],
        rows,
        "The optimum is robust only if the degrees agree and the minimum is interior and the "
        "data's own (supported: the data rise on both sides of it; spurious: the data are "
        "monotone or flat, the minimum is the polynomial's)."
        + (f" Chosen fit: {verdict['verdict']}: {verdict['reason']}." if verdict else ""),
    )


REPORT = StageReport(
    "Pressure sweep",
    rows=(
        Row("recommended_pressure", "supply pressure to set (recommended)", "MPa", MPa, ".3f"),
        Row("operating_pressure_rule", "rule that recommends it"),
        Row(
            "hydraulic_power.saved",
            "hydraulic power saved against the top of the range",
            "kW",
            1e-3,
            ".3g",
        ),
        Row("criterion", "error criterion"),
        Row("degree", "fit degree"),
        Row("optimal_pressure", "optimal working pressure (fit)", "MPa", MPa, ".3f"),
        Row("optimal_pressure_interior", "fitted minimum inside the range"),
        Row("raw_best_pressure", "best grid point", "MPa", MPa, ".3f"),
        Row("raw_best_at_edge", "best grid point at the edge"),
        Row("fitted_minimum_spread", "spread of fitted minima (degrees)", "MPa", MPa, ".3f"),
        Row("optimum_verdict.verdict", "fitted minimum against the data"),
        Row("load_pressure_check.passed", "p_L(max load) ≤ 2/3 p_s at the optimum"),
        Row(lambda r: len(r["unreachable"]), "unreachable (pressure, force) points"),
        Row("note", "note"),
    ),
    tables=(fits_table,),
)
