"""The report's sections of the design stages: sizing, pressure sweep, orthogonal test."""

from __future__ import annotations

from typing import Any

from hydrocli import paper
from hydrocli.report.spec import DASH, MISSING, PaperRow, Row, StageSpec, Table, fmt
from hydrocli.report.tables import LPM, MPa

__all__ = ["ENGINEERING", "SIZING", "PRESSURE_SWEEP", "ORTHOGONAL"]


# --------------------------------------------------------------------------- sizing
#: SI unit of a design check -> (display unit, scale from SI): engineering units in tables.
ENGINEERING = {
    "Pa": ("MPa", MPa),
    "m^3/s": ("L/min", LPM),
    "W": ("kW", 1e-3),
    "m": ("mm", 1e3),
    "m^2": ("mm²", 1e6),
    "m/s": ("m/s", 1.0),
    "m^3/rev": ("cm³/rev", 1e6),
}


def _sizing_checks(r: dict) -> Table | None:
    checks = r.get("checks")
    if not isinstance(checks, list):
        return None
    rows = []
    for c in checks:
        si = str(c.get("unit", ""))
        unit, scale = ENGINEERING.get(si, (si, 1.0))
        rows.append(
            [
                str(c.get("name", "")).replace("_", " "),
                fmt(c.get("value"), scale, ".4g", unit),
                f"{c.get('kind', '')} {fmt(c.get('limit'), scale, '.4g', unit)}",
                fmt(c.get("margin"), scale, ".3g", unit),
                "pass" if c.get("passed") else "FAIL",
            ]
        )
    return Table(
        "Design checks",
        ["check", "value", "limit", "margin", "result"],
        rows,
        "values in engineering units (the artefact keeps SI: Pa, m³/s, W, m)",
    )


def _sizing_requirements(r: dict) -> Table | None:
    req = r.get("requirements")
    if not isinstance(req, dict):
        return None
    shown = {"N": (1e-3, "kN"), "Pa": (MPa, "MPa"), "m": (1e3, "mm")}
    rows = []
    for k, v in req.items():
        if not isinstance(v, dict):
            continue
        scale, unit = shown.get(v.get("unit", ""), (1.0, v.get("unit", "")))
        rows.append(
            [k.replace("_", " "), fmt(v.get("value"), scale, unit=unit), str(v.get("from"))]
        )
    return Table("Requirements", ["requirement", "value", "from"], rows)


def _rod_note(r: dict) -> str:
    """The paper's inlet pressure against this run's cylinder (computed, not typed in)."""
    p_paper = paper.value("max_inlet_pressure")
    load = r["max_load_pressure"] * r["annulus_area"]
    rod = paper.implied_rod(r["bore"], load, p_paper)
    higher = r["max_load_pressure"] > p_paper
    return (
        f"paper's {p_paper * MPa:.2f} MPa implies d = {rod * 1e3:.1f} mm "
        f"at D = {r['bore'] * 1e3:.0f} mm; this run's d = {r['rod'] * 1e3:.0f} mm leaves a "
        + ("smaller annulus, hence a higher p_L" if higher else "larger annulus, hence a lower p_L")
    )


SIZING = StageSpec(
    "sizing",
    "Design sizing",
    rows=(
        Row("bore", "piston diameter D", "mm", 1e3),
        Row("rod", "rod diameter d", "mm", 1e3),
        Row("annulus_area", "annulus area A_p", "mm²", 1e6),
        Row("max_load_pressure", "load pressure p_L at max load", "MPa", MPa),
        Row("required_supply_pressure", "supply pressure p_L / (2/3)", "MPa", MPa),
        Row("flow_demand", "flow demand", "L/min", LPM),
        Row("pump_flow", "pump flow", "L/min", LPM),
        Row("motor_power_needed", "motor power needed", "kW", 1e-3),
        Row("valve_pressure_drop", "valve drop p_s - p_L at max load", "MPa", MPa),
        Row("valve_flow_at_drop", "valve flow at that drop", "L/min", LPM),
        Row("pressure_line_diameter", "pressure-line diameter", "mm", 1e3),
        Row("omega_h_with_load_spring", "ω_h (with load spring)", "rad/s"),
        Row("sensor_gain", "sensor gain K_fF", "mV/N", 1e3),
        Row("amplifier_gain", "amplifier gain K_a", "mA/V", 1e3),
        Row("checks_failed", "failed checks"),
    ),
    paper=(
        PaperRow(
            "max cylinder inlet (load) pressure",
            "max_load_pressure",
            "max_inlet_pressure",
            unit="MPa",
            scale=MPa,
            spec=".3f",
            note=_rod_note,
        ),
        PaperRow(
            "max working pressure (p_L ≤ 2/3 p_s)",
            "required_supply_pressure",
            "max_working_pressure",
            unit="MPa",
            scale=MPa,
            spec=".3f",
            note="1.5 × p_L: follows from the load pressure above",
        ),
        PaperRow(
            "sensor gain K_fF (Eq. 10)",
            "sensor_gain",
            "sensor_gain",
            unit="mV/N",
            scale=1e3,
            spec=".3g",
            comparable=False,
            note=lambda r: (
                "convention: Eq. 10 reads Table 1's 1000 kg as 10 kN (g = 10); with "
                f"g = {paper.G0} it is "
                f"{paper.misprint('sensor_gain_convention').corrected * 1e3:.4g} mV/N; "
                "this run's gain is the manifest's (equal to Eq. 10 by construction)"
            ),
        ),
        PaperRow(
            "amplifier gain K_a (Eq. 11)",
            "amplifier_gain",
            "amplifier_gain",
            unit="mA/V",
            scale=1e3,
            spec=".4g",
            comparable=False,
            note="convention: 810 mA / 24 V divides by the amplifier's supply voltage, not its "
            "input span (not given); this run's gain is the manifest's (equal by construction)",
        ),
    ),
    tables=(_sizing_requirements, _sizing_checks),
)


# --------------------------------------------------------------------------- pressure sweep
def _sweep_fits(r: dict) -> Table | None:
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


def _sweep_note(r: dict) -> str:
    text = (
        "paper: AMESim model with unpublished parameters, criterion 'cumulative error'; "
        f"ours: criterion {r.get('criterion', '?')}, degree-{r.get('degree', '?')} fit"
    )
    spread = r.get("fitted_minimum_spread")
    if isinstance(spread, int | float):
        text += f"; fitted minima over degrees spread {spread * MPa:.2f} MPa"
    if r.get("optimal_pressure_interior") is False:
        text += "; our minimum lies at the edge of the swept range (the error still falls there)"
    return text


PRESSURE_SWEEP = StageSpec(
    "pressure_sweep",
    "Pressure sweep",
    rows=(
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
    paper=(
        PaperRow(
            "optimal working pressure",
            "optimal_pressure",
            "optimal_pressure",
            unit="MPa",
            scale=MPa,
            spec=".3f",
            note=_sweep_note,
        ),
    ),
    tables=(_sweep_fits,),
)


# --------------------------------------------------------------------------- orthogonal
def _resp(r: dict) -> dict:
    return (r.get("responses") or {}).get(r.get("rank_by", "overshoot")) or {}


def _range_table_for(letters: dict[str, str]) -> Any:
    """The run's range analysis; factor columns headed with the paper's letters, if given."""

    def make(r: dict) -> Table | None:
        e = _resp(r)
        if not isinstance(e.get("R"), dict):
            return None
        names = list(e["R"])
        nlev = max((len(v) for v in (e.get("K") or {}).values()), default=0)
        head = [""] + [f"{letters.get(n, '')} {n}".strip() for n in names]
        rows = []
        for key in ("K", "k"):
            for i in range(nlev):
                rows.append([f"{key}{i + 1}"] + [fmt(_at(e.get(key, {}).get(n), i)) for n in names])
        rows.append(["R"] + [fmt(e["R"].get(n)) for n in names])
        rank = e.get("ranking") or []
        rows.append(["rank"] + [str(rank.index(n) + 1) if n in rank else DASH for n in names])
        rows.append(["best level"] + [fmt((e.get("best_level") or {}).get(n)) for n in names])
        unit = e.get("unit", "")
        return Table(
            f"Range analysis of {r.get('rank_by', 'overshoot')}"
            + (f" [{unit}]" if unit else "")
            + f" (this run, {r.get('array', '')})",
            head,
            rows,
            f"selected for identification: {fmt(r.get('selected'))}",
        )

    return make


def _at(v: Any, i: int) -> Any:
    return v[i] if isinstance(v, list) and i < len(v) else MISSING


_TABLE_MISPRINTS = ("table2_E_level4", "table3_D_levels", "table4_column_C")


def _misprint_text(key: str) -> str:
    m = paper.misprint(key)
    return (
        f"{m.where}: {m.reason} (printed {fmt(m.printed, spec='.6g')}; "
        f"corrected {fmt(m.corrected, spec='.6g')})"
    )


def _paper_table4(r: dict) -> Table | None:
    names = list(paper.TABLE4)
    rows = []
    sums = {n: paper.TABLE4[n][0] for n in names}  # K: level sums
    means = {n: paper.TABLE4[n][1] for n in names}  # k: level means
    for key, column in (("K", sums), ("k", means)):
        for i in range(4):
            rows.append([f"{key}{i + 1}"] + [fmt(column[n][i], spec=".6g") for n in names])
    rows.append(["R"] + [fmt(paper.TABLE4[n][2], spec=".6g") for n in names])
    order = list(paper.value("table4_ranking"))
    rows.append(["rank"] + [str(order.index(n) + 1) for n in names])
    wrong = paper.misprint("identified_parameters_text")
    return Table(
        "Paper Table 4 (overshoot, as printed)",
        [""] + [f"{paper.FACTOR_LETTERS[n]} {n}" for n in names],
        rows,
        f"Paper's abstract and conclusion identify {' and '.join(wrong.corrected)}; "
        + "; ".join(_misprint_text(k) for k in (*_TABLE_MISPRINTS, wrong.key))
        + ".",
    )


def _selected_note(r: dict) -> str:
    text = f"our ranking by {r.get('rank_by')}: {' > '.join(r.get('ranking', []))}"
    skipped = r.get("not_selected_confounded")
    if skipped:
        text += (
            f"; {', '.join(skipped)} skipped: enters Eq. 12 only through the DC gain, "
            "confounded with the gain parameter already selected"
        )
    return text


_R_NOTE = (
    "units differ: the paper prints overshoot 0.5–0.9 as '%' on levels in unstated "
    "units; ours is % overshoot on this run's levels — compare rankings"
)


def _r_row(i: int, name: str) -> PaperRow:
    def ours(r: dict) -> Any:
        return _resp(r)["R"][name]

    return PaperRow(
        f"Table 4 range R, {paper.FACTOR_LETTERS[name]} ({name})",
        ours,
        "table4_R",
        index=i,
        spec=".4g",
        comparable=False,
        note=_R_NOTE,
        missing=lambda r: (
            f"{name} is not a factor of this run's design ({', '.join(_resp(r)['R'])})"
        ),
    )


def _run_numbers(flag: str) -> Any:
    """``flags.unstable`` ([16]) as "run #16" (a run number, never read as a count)."""

    def get(r: dict) -> str:
        runs = r["flags"][flag]
        return ", ".join(f"#{n}" for n in runs) if runs else "none"

    return get


ORTHOGONAL = StageSpec(
    "orthogonal",
    "Orthogonal test",
    rows=(
        Row("array", "orthogonal array"),
        Row("runs", "runs"),
        Row("mode", "mode"),
        Row("rank_by", "ranked by"),
        Row("ranking", "ranking (largest R first)"),
        Row("selected", "selected for identification"),
        Row(lambda r: r.get("not_selected_confounded", []), "skipped (confounded gain parameters)"),
        Row(_run_numbers("unstable"), "unstable runs (run numbers)"),
        Row(_run_numbers("not_settled"), "runs not settled (run numbers)"),
    ),
    paper=(
        PaperRow(
            "orthogonal array",
            "array",
            "orthogonal_array",
            note="the manifest's factors and level counts decide the array",
        ),
        *(_r_row(i, n) for i, n in enumerate(paper.FACTOR_LETTERS)),
        PaperRow(
            "Table 4 ranking (largest R first)",
            "ranking",
            "table4_ranking",
            comparable=False,
            note="different plant, levels and units; see the two range tables",
        ),
        PaperRow(
            "chosen parameters to identify",
            "selected",
            "identified_parameters",
            note=_selected_note,
        ),
    ),
    tables=(_range_table_for({}),),
    paper_tables=(_range_table_for(paper.FACTOR_LETTERS), _paper_table4),
)
