"""The report's per-stage content: key rows, paper comparisons and extra tables.

Edit here when a stage's results change: every entry is a key path into the stage's
``results`` (one spelling per quantity, listed in docs/artefacts.md), so a missing key shows as
"—" instead of breaking the report.  The paper's numbers come from :mod:`hydrocli.paper`; the
paper rows and tables appear only for a manifest with ``reference: paper``.
"""

from __future__ import annotations

from typing import Any

from hydrocli import paper
from hydrocli.report.loop_tables import loop_table, versus_table
from hydrocli.report.spec import DASH, MISSING, PaperRow, Row, StageSpec, Table, fmt, lookup
from hydrocli.stages.plotting import ZOOMABLE

__all__ = [
    "nested_table",
    "rows_table",
    "header",
    "cell",
    "spec_for",
    "ENGINEERING",
    "METRIC_UNITS",
    "ZOOMABLE",
]

MPa = 1e-6
LPM = 6e4


# --------------------------------------------------------------------------- helpers
def nested_table(
    key: str, title: str, columns: tuple[tuple[str, str, float, str], ...] = (), note: str = ""
) -> Any:
    """A table factory for a results dict of dicts (rows = outer keys).

    ``columns``: (inner dotted key, header, scale, format); default every scalar inner key.

    Parameters
    ----------
    key : str
        Dotted key of the dict of dicts in the results.
    title : str
        Table title.
    columns : tuple of (str, str, float, str), optional
        The columns to show.
    note : str, optional
        Shown under the table.

    Returns
    -------
    callable
        ``make(results) -> Table or None``.
    """

    def make(r: dict) -> Table | None:
        data = lookup(r, key)
        if not isinstance(data, dict) or not data:
            return None
        if isinstance(next(iter(data.values())), list):  # list-of-rows form
            return None
        cols = columns or tuple((k, k, 1.0, ".4g") for k in _scalar_keys(data))
        rows = [[str(name)] + [_nested_cell(v, c) for c in cols] for name, v in data.items()]
        return Table(title, [""] + [c[1] for c in cols], rows, note)

    return make


def _nested_cell(v: Any, col: tuple[str, str, float, str]) -> str:
    value = lookup(v, col[0]) if isinstance(v, dict) else MISSING
    if col[0].startswith("paper") and (value is None or value is MISSING):
        return "— (not in the paper)"
    if "settl" in col[0] and (value is None or isinstance(value, float) and value != value):
        return "not settled"
    return fmt(value, col[2], col[3])


def _scalar_keys(data: dict) -> list[str]:
    keys: list[str] = []
    for v in data.values():
        if isinstance(v, dict):
            keys += [
                k for k, x in v.items() if isinstance(x, int | float | str | bool) and k not in keys
            ]
    return keys[:10]


_FIRST = ("scenario", "controller", "segment", "quantity", "paper", "ours")
_LAST = ("explanation", "note")
#: Units of the step-metric columns (control.metrics; the bench's force in N, the model's
#: sensor output in V): a header reads "settling time 2 % [s]".
METRIC_UNITS = {
    "settling_time_2": "s",
    "settling_time_5": "s",
    "rise_time": "s",
    "peak_time": "s",
    "overshoot": "%",
}
_HEADERS = {"settling_time_2": "settling time 2 %", "settling_time_5": "settling time 5 %"}


def header(key: str, units: dict[str, str] | None = None) -> str:
    """A column heading with its unit: ``settling_time_2`` -> ``settling time 2 % [s]``.

    Parameters
    ----------
    key : str
        The column's results key.
    units : dict of str to str, optional
        Units of further keys (beside :data:`METRIC_UNITS`).

    Returns
    -------
    str
    """
    unit = {**METRIC_UNITS, **(units or {})}.get(key, "")
    text = _HEADERS.get(key, key.replace("_", " "))
    return f"{text} [{unit}]" if unit else text


def rows_table(key: str, title: str, note: str = "", units: dict[str, str] | None = None) -> Any:
    """A table factory for a results list of flat dicts (e.g. ``bench``'s ``table``).

    Columns: names first (scenario, controller, ...), numbers, long text last -- JSON objects
    come back with sorted keys, so the order is set here.

    Parameters
    ----------
    key : str
        Dotted key of the list in the results.
    title : str
        Table title.
    note : str, optional
        Shown under the table.
    units : dict of str to str, optional
        Units of columns beyond the step metrics (:data:`METRIC_UNITS`), e.g. ``{"iae": "V*s"}``.

    Returns
    -------
    callable
        ``make(results) -> Table or None``.
    """

    def make(r: dict) -> Table | None:
        data = lookup(r, key)
        if not isinstance(data, list) or not data or not isinstance(data[0], dict):
            return None
        keys = [
            k for k in data[0] if isinstance(data[0][k], int | float | str | bool | list | None)
        ]
        cols = (
            [k for k in _FIRST if k in keys]
            + [k for k in keys if k not in _FIRST + _LAST]
            + [k for k in _LAST if k in keys]
        )
        rows = [[cell(c, d.get(c)) for c in cols] for d in data]
        return Table(title, [header(c, units) for c in cols], rows, note)

    return make


def cell(key: str, value: Any) -> str:
    """A table cell; an undefined settling time reads "not settled", not "n/a".

    Parameters
    ----------
    key : str
        The column's key.
    value : object
        The value.

    Returns
    -------
    str
    """
    undefined = value is None or isinstance(value, float) and value != value
    if key.startswith("paper") and undefined:
        return "— (not in the paper)"
    if "settl" in key and undefined:
        return "not settled"
    return fmt(value)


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


# --------------------------------------------------------------------------- datagen
DATAGEN = StageSpec(
    "datagen",
    "Identification data",
    rows=(
        Row("source", "source"),
        Row("configuration", "configuration"),
        Row("excitation.kind", "excitation"),
        Row("excitation.n_steps", "random steps"),
        Row("samples", "samples"),
        Row("sample_time", "sample time", "s"),
        Row("duration", "duration", "s"),
        Row("force.min", "force min", "N"),
        Row("force.max", "force max", "N"),
        Row("u.rms", "input rms", "V"),
        Row("noise_rms", "noise rms", "N"),
        Row("tracking_rms", "tracking error rms", "N"),
        Row("reachable", "all forces reachable"),
        Row("file", "imported from"),
    ),
    paper=(
        PaperRow(
            "random steps in the record",
            "excitation.n_steps",
            "datagen_steps",
            spec="d",
            tol=0.0,
            note="the manifest's choice (quick: a shorter record)",
        ),
        PaperRow(
            "record duration",
            "duration",
            "datagen_duration",
            unit="s",
            spec=".3g",
            note="the manifest's choice",
        ),
        PaperRow(
            "sample time",
            "sample_time",
            "datagen_sample_time",
            unit="s",
            spec=".3g",
            note="the manifest's choice",
        ),
    ),
)


# --------------------------------------------------------------------------- identify
def _convention(r: dict) -> str:
    return str(r["initial"])


def _fit(estimator: str, window: str) -> Any:
    return lambda r: (
        r["fit_percent"][estimator if estimator != "final" else "oe_nls"][window][_convention(r)]
        if estimator != "final"
        else r["fit_percent_final"][window][_convention(r)]
    )


def _fit_note(estimator: str, window: str) -> Any:
    def note(r: dict) -> str:
        src = (
            r.get("fit_percent_final")
            if estimator == "final"
            else (r.get("fit_percent") or {}).get(estimator)
        )
        conv = (src or {}).get(window) or {}
        each = ", ".join(f"{k} {v:.1f} %" for k, v in conv.items() if isinstance(v, int | float))
        return "paper: AMESim data, initial-state convention not stated; ours by convention: " + (
            each or "—"
        )

    return note


def _fit_table(r: dict) -> Table | None:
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


def _estimates_table(r: dict) -> Table | None:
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


def _not_identified(r: dict) -> str:
    return (
        f"not identified in this run: the free parameters were {', '.join(r['free'])} "
        f"(chosen by {r.get('parameters_source', 'the manifest')})"
    )


IDENTIFY = StageSpec(
    "identify",
    "Identification",
    rows=(
        Row("free", "identified parameters"),
        Row("parameters_source", "chosen by"),
        Row("parameters.K_q", "K_q", "m³/s", 1.0, ".4g"),
        Row("parameters.omega_r", "ω_r", "rad/s", 1.0, ".4g"),
        Row("model_source", "model used downstream"),
        Row("dc_gain", "DC gain", "V/V"),
        Row(_fit("final", "estimation"), "fit, estimation window", "%", 1.0, ".1f"),
        Row(_fit("final", "validation"), "fit, validation window", "%", 1.0, ".1f"),
        Row(_fit("plain_tf", "validation"), "plain TF fit, validation window", "%", 1.0, ".1f"),
        Row("estimators.oe_nls.converged", "output-error fit converged"),
        Row(_confounded, "confounded parameters"),
        Row(_not_evaluated, "checks not evaluable"),
        Row("io", "input → output"),
        Row("warnings", "warnings"),
    ),
    paper=(
        PaperRow(
            "fit before preprocessing (whole record)",
            _fit("raw_oe_nls", "raw_full"),
            "fit_before_percent",
            unit="%",
            spec=".1f",
            tol=0.1,
            note=_fit_note("raw_oe_nls", "raw_full"),
        ),
        PaperRow(
            "fit after preprocessing (validation window)",
            _fit("final", "validation"),
            "fit_after_percent",
            unit="%",
            spec=".1f",
            tol=0.1,
            note=_fit_note("final", "validation"),
        ),
        PaperRow(
            "K_q (flow gain)",
            "parameters.K_q",
            "K_q",
            spec=".3g",
            comparable=False,
            missing=_not_identified,
            note="the paper's K_q multiplies its own normalised numerator "
            "(107.74 s² + 8.62e4) in unstated units; ours is m³/s per unit opening",
        ),
        PaperRow(
            "ω_r",
            "parameters.omega_r",
            "omega_r",
            spec=".3g",
            comparable=False,
            missing=_not_identified,
            note="the paper calls it a 'stiffness damping ratio' (unit unstated); ours is "
            "the real pole of Eq. 12 in rad/s",
        ),
    ),
    tables=(_fit_table, _estimates_table),
)


# --------------------------------------------------------------------------- tune
def _first_scenario(r: dict) -> str:
    """The manifest's first scenario (``scenario_order`` keeps the order; ``metrics``, a JSON
    object, does not)."""
    return str(r["scenario_order"][0])


def _step(controller: str, metric: str = "settling_time_2") -> Any:
    """A metric of the first scenario's step segment for one controller."""

    def get(r: dict) -> Any:
        segs = r["metrics"][_first_scenario(r)][controller]
        return (segs.get("step") or next(iter(segs.values())))[metric]

    return get


def _improvement(r: dict) -> float:
    pid, bp = _step("pid")(r), _step("bppid")(r)
    return 100.0 * (pid - bp) / pid


def _improvement_note(r: dict) -> str:
    m = paper.misprint("improvement_percent")
    t_pid, t_bp = paper.value("pid_settling_time"), paper.value("bppid_settling_time")
    return (
        f"paper's own numbers give ({t_pid:g}-{t_bp:g})/{t_pid:g} = {m.corrected:.1f} % (and "
        f"its text says {paper.value('bppid_settling_reduction'):g} s shorter): its "
        f"{m.printed:.0f} % is not reproducible from them"
    )


_GAIN_NOTE = (
    "per-sample gains at our sample time; the paper gives neither the network's "
    "initial weights, learning rate, gain ranges nor its sample time"
)


def _gain(i: int) -> Any:
    return lambda r: r["controllers"]["bppid"]["final_gains"][i]


TUNE = StageSpec(
    "tune",
    "Controller tuning",
    rows=(
        Row("model.source", "plant model"),
        Row("sample_time", "sample time", "s"),
        Row("controller_order", "controllers"),
        Row("headline", "BP-PID credit (initial gains vs learning)"),
        Row(_step("pid"), "PID settling time (2 %)", "s", 1.0, ".3g"),
        Row(_step("optimised"), "optimised PID settling time (2 %)", "s", 1.0, ".3g"),
        Row(_step("bppid"), "BP-PID settling time (2 %)", "s", 1.0, ".3g"),
        Row(_step("pid", "overshoot"), "PID overshoot", "%", 1.0, ".3g"),
        Row(_step("optimised", "overshoot"), "optimised PID overshoot", "%", 1.0, ".3g"),
        Row(_step("bppid", "overshoot"), "BP-PID overshoot", "%", 1.0, ".3g"),
        Row("controllers.pid.initial_gains", "PID gains (kp, ki, kd per sample)"),
        Row("controllers.optimised.initial_gains", "optimised PID gains"),
        Row("controllers.bppid.final_gains", "BP-PID final gains"),
        Row("robustness.draws", "robustness: plants drawn"),
        Row("robustness.verdict", "robustness verdict"),
        Row("controllers.pid.margins.gain_margin_db", "PID gain margin", "dB", 1.0, ".3g"),
        Row("controllers.pid.margins.phase_margin_deg", "PID phase margin", "°", 1.0, ".3g"),
        Row(
            "controllers.optimised.margins.gain_margin_db",
            "optimised PID gain margin",
            "dB",
            1.0,
            ".3g",
        ),
        Row(
            "controllers.optimised.margins.phase_margin_deg",
            "optimised PID phase margin",
            "°",
            1.0,
            ".3g",
        ),
    ),
    paper=(
        PaperRow(
            "PID settling time (unit step)",
            _step("pid"),
            "pid_settling_time",
            unit="s",
            spec=".3g",
            tol=0.15,
            note="same per-sample gains on our identified/sampled model; the paper's "
            "Simulink setup (sample time, gain convention, band) is not stated",
        ),
        PaperRow(
            "BP-PID settling time (unit step)",
            _step("bppid"),
            "bppid_settling_time",
            unit="s",
            spec=".3g",
            tol=0.15,
            note="online learning from seeded weights; the paper gives neither "
            "its initial weights, learning rate nor gain ranges",
        ),
        PaperRow(
            "BP-PID improvement over PID",
            _improvement,
            "improvement_percent",
            unit="%",
            spec=".0f",
            tol=0.05,
            note=_improvement_note,
        ),
        *(
            PaperRow(
                f"BP-PID final {g}",
                _gain(i),
                "bppid_final_gains",
                index=i,
                spec=".3g",
                comparable=False,
                note=_GAIN_NOTE,
            )
            for i, g in enumerate(("Kp", "Ki", "Kd"))
        ),
        PaperRow(
            "PID gains used (kp, ki, kd)",
            "controllers.pid.initial_gains",
            "pid_gains",
            spec=".3g",
            note="the manifest's controller gains",
        ),
    ),
    tables=(
        rows_table(
            "table",
            "Step metrics per scenario and controller",
            "first step of each scenario on the model; signals in sensor volts",
            units={
                "iae": "V·s",
                "itae": "V·s²",
                "control_effort": "V·s",
                "settling_time": "s",
                "settling_band": "fraction of the step",
            },
        ),
        loop_table,
        nested_table(
            "bppid_credit.variants",
            "BP-PID: learning vs the same network frozen vs a fixed PID at its initial gains "
            "(first scenario, over the seeded networks)",
            (
                ("settling_time_2.mean", "t_s mean [s]", 1.0, ".3g"),
                ("settling_time_2.std", "t_s sd [s]", 1.0, ".2g"),
                ("overshoot.mean", "overshoot mean [%]", 1.0, ".3g"),
                ("overshoot.std", "overshoot sd [%]", 1.0, ".2g"),
                ("iae.mean", "IAE mean", 1.0, ".4g"),
                ("iae.std", "IAE sd", 1.0, ".2g"),
            ),
            "the fixed PID at the network's initial gains shows what the random initial "
            "weights give without any learning",
        ),
        nested_table(
            "bppid_learning",
            "BP-PID online learning vs the same network frozen (whole-run IAE)",
            (
                ("iae_learning", "IAE learning [V·s]", 1.0, ".4g"),
                ("iae_frozen", "IAE frozen [V·s]", 1.0, ".4g"),
                ("improvement_percent", "change [%]", 1.0, ".3g"),
            ),
            "positive = learning lowers the whole-run IAE against the same seeded network "
            "with learning off",
        ),
        nested_table(
            "robustness.summary",
            "Robustness: Monte Carlo over drawn plants (identified covariance or fixed spreads)",
            (
                ("settling_time.median", "settling median [s]", 1.0, ".3g"),
                ("settling_time.p95", "settling p95 [s]", 1.0, ".3g"),
                ("overshoot.median", "overshoot median [%]", 1.0, ".3g"),
                ("overshoot.p95", "overshoot p95 [%]", 1.0, ".3g"),
                ("settled_fraction", "settled [%]", 100.0, ".0f"),
                ("gain_margin.p05", "GM p5 [dB]", 1.0, ".3g"),
                ("gain_margin.median", "GM median [dB]", 1.0, ".3g"),
                ("gain_margin.p95", "GM p95 [dB]", 1.0, ".3g"),
                ("phase_margin.p05", "PM p5 [°]", 1.0, ".3g"),
                ("phase_margin.median", "PM median [°]", 1.0, ".3g"),
                ("phase_margin.p95", "PM p95 [°]", 1.0, ".3g"),
            ),
        ),
    ),
)


# --------------------------------------------------------------------------- bench
_BENCH_NOTE = (
    "our bench is the simulator (or your DAQ) running the manifest's plant; the "
    "paper's is its physical rig, settling criterion unstated"
)


def _bench_step(controller: str) -> Any:
    return lambda r: r["controllers"][controller]["step"]["settling_time_2"]


BENCH = StageSpec(
    "bench",
    "Bench validation",
    rows=(
        Row("target", "target"),
        Row("identity", "device"),
        Row("rate", "loop rate", "Hz"),
        Row("samples_per_run", "samples per controller"),
        Row(_bench_step("pid"), "PID settling (first step, 2 %)", "s", 1.0, ".3g"),
        Row(_bench_step("bppid"), "BP-PID settling (first step, 2 %)", "s", 1.0, ".3g"),
    ),
    paper=(
        PaperRow(
            "bench PID settling (5000 N step)",
            _bench_step("pid"),
            "bench_pid_settling_time",
            unit="s",
            spec=".3g",
            tol=0.15,
            note=_BENCH_NOTE,
        ),
        PaperRow(
            "bench BP-PID settling (5000 N step)",
            _bench_step("bppid"),
            "bench_bppid_settling_time",
            unit="s",
            spec=".3g",
            tol=0.15,
            note=_BENCH_NOTE,
        ),
    ),
    tables=(
        versus_table,
        rows_table("table", "Bench step (first step of the profile)"),  # s and % (METRIC_UNITS)
        nested_table(
            "controllers",
            "Per controller",
            (
                ("step.settling_time_2", "settling 2 % [s]", 1.0, ".3g"),
                ("step.overshoot", "overshoot [%]", 1.0, ".3g"),
                ("step.rise_time", "rise time [s]", 1.0, ".3g"),
                ("timing.overruns", "overruns", 1.0, "g"),
                ("missed", "missed samples", 1.0, "g"),
                ("final_gains", "final gains", 1.0, ".3g"),
            ),
        ),
    ),
)


SPECS: dict[str, StageSpec] = {
    s.name: s for s in (SIZING, PRESSURE_SWEEP, ORTHOGONAL, DATAGEN, IDENTIFY, TUNE, BENCH)
}


def spec_for(stage: str) -> StageSpec:
    """The stage's spec; a stage without one gets a generic section (all scalar results).

    Parameters
    ----------
    stage : str
        The stage's name.

    Returns
    -------
    StageSpec
    """
    return SPECS.get(stage) or StageSpec(stage, stage.replace("_", " ").capitalize())
