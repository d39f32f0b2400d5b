"""The paper's side of each stage's report section: its numbers beside ours, and its tables.

A :class:`PaperRow` names where our value is in a stage's ``results`` and the key of the
paper's value in :mod:`hydrocli.paper`; :func:`compare` formats both and says whether they
agree.  :data:`PAPER` holds each stage's rows and tables, shown only for a manifest with
``reference: paper``; a stage's own rows and tables are on its
:class:`~hydrocli.stages.base.Stage` (``report``).  The paper's numbers are for display beside
ours only: nothing computes with them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from hydrocli import paper
from hydrocli.rows import DASH, MISSING, Keys, MPa, Table, TableMaker, fmt, lookup
from hydrocli.stages.bench.report import settling
from hydrocli.stages.identify.report import fit
from hydrocli.stages.orthogonal.report import range_table, response
from hydrocli.stages.tune.report import step

__all__ = ["PaperRow", "PaperSection", "PaperComparison", "compare", "PAPER"]


@dataclass(frozen=True)
class PaperRow:
    """One number the paper reports, beside ours.

    ``ours``: where our value is (as :class:`hydrocli.rows.Row`'s ``key``); ``ref``: the key
    of the paper's value in :data:`hydrocli.paper.REFERENCES` (``index`` picks one element of
    a tuple value); ``unit``/``scale``/``spec`` display both values.  ``tol`` is the relative
    difference still called agreement; ``comparable=False`` marks numbers in units or
    conventions that differ (then no agreement is claimed).  ``note`` says why they differ and
    ``missing`` why ours is absent (a string, or a callable of the results).
    """

    label: str
    ours: Keys | None
    ref: str
    index: int | None = None
    unit: str = ""
    scale: float = 1.0
    spec: str = ".4g"
    tol: float = 0.05
    comparable: bool = True
    note: str | Callable[[dict], str] = ""
    missing: str | Callable[[dict], str] = "this stage's results have no such value"

    @property
    def printed(self) -> Any:
        """The paper's value (SI), from :mod:`hydrocli.paper`."""
        v = paper.value(self.ref)
        return v[self.index] if self.index is not None else v


@dataclass(frozen=True)
class PaperSection:
    """The paper's side of a stage's section: comparison rows, and tables shown before the
    stage's own (one with the same title replaces the stage's)."""

    rows: tuple[PaperRow, ...] = ()
    tables: tuple[TableMaker, ...] = ()


# --------------------------------------------------------------------------- comparison
@dataclass
class PaperComparison:
    """One paper number beside ours, as shown: formatted values, their relative difference,
    the verdict and why."""

    stage: str
    label: str
    paper: str
    ours: str
    delta: str
    verdict: str  # agrees | differs | not comparable | not run | not reported
    note: str


def compare(stage: str, row: PaperRow, results: dict | None, ran: bool) -> PaperComparison:
    """Our value beside the paper's, the relative difference and a short reason."""
    paper_value = row.printed
    ours = lookup(results, row.ours) if ran else MISSING
    paper_txt = fmt(paper_value, row.scale, row.spec, row.unit)
    if not ran:
        return PaperComparison(stage, row.label, paper_txt, DASH, DASH, "not run", "")
    if ours is MISSING:
        return PaperComparison(
            stage,
            row.label,
            paper_txt,
            DASH,
            DASH,
            "not reported",
            _note(row, results, row.missing),
        )
    if isinstance(ours, float) and not math.isfinite(ours):
        text = "not settled" if "settl" in row.label.lower() else fmt(ours)
        return PaperComparison(
            stage, row.label, paper_txt, text, DASH, "differs", _note(row, results)
        )
    delta, verdict = _delta(ours, paper_value, row)
    note = _note(row, results) if verdict != "agrees" else ""
    return PaperComparison(
        stage, row.label, paper_txt, fmt(ours, row.scale, row.spec, row.unit), delta, verdict, note
    )


def _note(row: PaperRow, results: dict | None, note: Any = None) -> str:
    note = row.note if note is None else note
    try:
        return note(results or {}) if callable(note) else note
    except Exception:  # a note built from absent results: leave it out
        return "" if note is row.note else "this stage's results have no such value"


def _delta(ours: Any, paper: Any, row: PaperRow) -> tuple[str, str]:
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in (ours, paper))
    if numeric:
        if not (math.isfinite(ours) and math.isfinite(paper)):
            return DASH, "differs"
        rel = (ours - paper) / abs(paper) if paper else math.inf
        if not row.comparable:
            return DASH, "not comparable"
        if row.unit == "%":  # a percentage: its difference in points, not relative
            return f"{ours - paper:+.1f} points", "agrees" if abs(rel) <= row.tol else "differs"
        text = (
            f"{100 * rel:+.0f} %"
            if math.isfinite(rel) and abs(rel) < 1e3
            else f"x {ours / paper:.3g}"
            if paper
            else DASH
        )
        return text, "agrees" if abs(rel) <= row.tol else "differs"
    if isinstance(ours, list | tuple) and isinstance(paper, list | tuple):
        same = list(map(str, ours)) == list(map(str, paper))
        same_set = set(map(str, ours)) == set(map(str, paper))
        if not row.comparable:
            return DASH, "not comparable"
        return (
            "same" if same else "same set" if same_set else "different"
        ), "agrees" if same_set else "differs"
    if not row.comparable:
        return DASH, "not comparable"
    return DASH, "agrees" if str(ours) == str(paper) else "differs"


# --------------------------------------------------------------------------- sizing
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


SIZING = PaperSection(
    (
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
    )
)


# --------------------------------------------------------------------------- pressure sweep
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


PRESSURE_SWEEP = PaperSection(
    (
        PaperRow(
            "optimal working pressure",
            "optimal_pressure",
            "optimal_pressure",
            unit="MPa",
            scale=MPa,
            spec=".3f",
            note=_sweep_note,
        ),
    )
)


# --------------------------------------------------------------------------- orthogonal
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
        return response(r)["R"][name]

    return PaperRow(
        f"Table 4 range R, {paper.FACTOR_LETTERS[name]} ({name})",
        ours,
        "table4_R",
        index=i,
        spec=".4g",
        comparable=False,
        note=_R_NOTE,
        missing=lambda r: (
            f"{name} is not a factor of this run's design ({', '.join(response(r)['R'])})"
        ),
    )


ORTHOGONAL = PaperSection(
    (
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
    # the lettered range table replaces the stage's own (same title), the paper's beside it
    tables=(range_table(paper.FACTOR_LETTERS), _paper_table4),
)


# --------------------------------------------------------------------------- datagen
DATAGEN = PaperSection(
    (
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
    )
)


# --------------------------------------------------------------------------- identify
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


def _not_identified(r: dict) -> str:
    return (
        f"not identified in this run: the free parameters were {', '.join(r['free'])} "
        f"(chosen by {r.get('parameters_source', 'the manifest')})"
    )


IDENTIFY = PaperSection(
    (
        PaperRow(
            "fit before preprocessing (whole record)",
            fit("raw_oe_nls", "raw_full"),
            "fit_before_percent",
            unit="%",
            spec=".1f",
            tol=0.1,
            note=_fit_note("raw_oe_nls", "raw_full"),
        ),
        PaperRow(
            "fit after preprocessing (validation window)",
            fit("final", "validation"),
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
    )
)


# --------------------------------------------------------------------------- tune
def _improvement(r: dict) -> float:
    pid, bp = step("pid")(r), step("bppid")(r)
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


TUNE = PaperSection(
    (
        PaperRow(
            "PID settling time (unit step)",
            step("pid"),
            "pid_settling_time",
            unit="s",
            spec=".3g",
            tol=0.15,
            note="same per-sample gains on our identified/sampled model; the paper's "
            "Simulink setup (sample time, gain convention, band) is not stated",
        ),
        PaperRow(
            "BP-PID settling time (unit step)",
            step("bppid"),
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
            note="the study's PID: the manifest's gains, or designed from the bench",
        ),
    )
)


# --------------------------------------------------------------------------- bench
_BENCH_NOTE = (
    "our bench is the simulator (or your DAQ) running the manifest's plant; the "
    "paper's is its physical rig, settling criterion unstated"
)

BENCH = PaperSection(
    (
        PaperRow(
            "bench PID settling (5000 N step)",
            settling("pid"),
            "bench_pid_settling_time",
            unit="s",
            spec=".3g",
            tol=0.15,
            note=_BENCH_NOTE,
        ),
        PaperRow(
            "bench BP-PID settling (5000 N step)",
            settling("bppid"),
            "bench_bppid_settling_time",
            unit="s",
            spec=".3g",
            tol=0.15,
            note=_BENCH_NOTE,
        ),
    )
)

#: Stage name -> the paper's rows and tables for its section.
PAPER: dict[str, PaperSection] = {
    "sizing": SIZING,
    "pressure_sweep": PRESSURE_SWEEP,
    "orthogonal": ORTHOGONAL,
    "datagen": DATAGEN,
    "identify": IDENTIFY,
    "tune": TUNE,
    "bench": BENCH,
}
