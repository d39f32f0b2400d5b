"""The paper audit, claim by claim: each claim of :data:`hydrocli.paper.CLAIMS` checked.

A check reads this run's results (and the pressure sweep's per-force errors) and the paper's
own numbers, and returns what this run measured, a verdict and the reason:

``reproduced``
    this run shows what the paper states (within the tolerance the reason names);
``differs``
    this run shows something else;
``contradicted by the paper itself``
    the paper's own numbers disagree (computed here, not typed in);
``not testable here``
    a diagram, a definition, a setting this run takes as given, or a value it was built to
    match -- the reason says which.

The internal-consistency computations (:func:`eq14_omega_m`, :func:`eq15_poles`, ...) use
only the paper's printed numbers; tests check each against a hand calculation.  Only
:mod:`hydrocli.report` imports this module, and only for a manifest with ``reference: paper``.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hydrocli import paper

__all__ = [
    "REPRODUCED",
    "DIFFERS",
    "SELF",
    "UNTESTABLE",
    "VERDICTS",
    "Absent",
    "ClaimRow",
    "Evidence",
    "CSV_NAME",
    "JSON_NAME",
    "CHECKS",
    "evaluate",
    "misprint_rows",
    "verdict_counts",
    "write",
    "to_csv",
    "to_json",
    "eq14_omega_m",
    "eq15_omega_m",
    "eq14_denominator",
    "eq15_poles",
    "eq14_poles",
    "eq15_dc_gain",
    "eq14_dc_gain",
    "improvement_percent",
    "inlet_pressure_table1",
    "table4_recomputed",
    "eq16_hidden_range",
    "sensor_gain_with_g0",
    "valve_coefficient_ratio",
]

REPRODUCED = "reproduced"
DIFFERS = "differs"
SELF = "contradicted by the paper itself"
UNTESTABLE = "not testable here"
VERDICTS = (REPRODUCED, DIFFERS, SELF, UNTESTABLE)
DASH = "—"
MPa = 1e-6


# --------------------------------------------------------------------------- paper-only maths
def eq14_omega_m() -> float:
    """omega_m [rad/s] of Eq. 14's numerator ``107.74 s^2 + 8.62e4`` (= s^2/omega_m^2 + 1).

    Returns
    -------
    float
        ``sqrt(8.62e4 / 107.74)``.
    """
    a, _, c = paper.EQ14_NUMERATOR
    return math.sqrt(c / a)


def eq15_omega_m() -> float:
    """omega_m [rad/s] of Eq. 15's numerator ``5.92e-2 s^2 + 3.26``.

    Returns
    -------
    float
        ``sqrt(3.26 / 5.92e-2)``.
    """
    a, _, c = paper.EQ15_NUMERATOR
    return math.sqrt(c / a)


def eq14_denominator(omega_r: float | None = None) -> tuple[float, ...]:
    """Eq. 14's denominator ``(s/omega_r + 1)(s^2/59536 + 1.64e-3 s + 1)``, expanded.

    Parameters
    ----------
    omega_r : float, optional
        Default: the paper's identified 0.277.

    Returns
    -------
    tuple of float
        Coefficients, highest power first (its s coefficient is ``1.64e-3 + 1/omega_r``).
    """
    w = paper.value("omega_r") if omega_r is None else omega_r
    return paper.expand_eq14(paper.value("K_q"), w)[1]


def eq15_poles() -> np.ndarray:
    """Poles of Eq. 15 as printed (roots of its denominator), sorted.

    Returns
    -------
    numpy.ndarray
        Complex poles [rad/s].
    """
    return np.sort_complex(np.roots(paper.EQ15_DENOMINATOR))


def eq14_poles(omega_r: float | None = None) -> np.ndarray:
    """Poles of Eq. 14's structure at ``omega_r`` (default 0.277), sorted.

    Parameters
    ----------
    omega_r : float, optional
        The real pole's frequency.

    Returns
    -------
    numpy.ndarray
        Complex poles [rad/s]: ``-omega_r`` and the hydraulic pair.
    """
    return np.sort_complex(np.roots(eq14_denominator(omega_r)))


def eq15_dc_gain() -> float:
    """DC gain of Eq. 15 as printed (numerator over denominator constant).

    Returns
    -------
    float
    """
    return paper.EQ15_NUMERATOR[-1] / paper.EQ15_DENOMINATOR[-1]


def eq14_dc_gain() -> float:
    """DC gain of Eq. 14 at the identified K_q: ``K_q 8.62e4``.

    Returns
    -------
    float
    """
    return paper.value("K_q") * paper.EQ14_NUMERATOR[-1]


def improvement_percent() -> float:
    """The BP-PID's settling-time improvement from the paper's own settling times [%].

    Returns
    -------
    float
        ``100 (0.9 - 0.02) / 0.9``.
    """
    t_pid, t_bp = paper.value("pid_settling_time"), paper.value("bppid_settling_time")
    return 100.0 * (t_pid - t_bp) / t_pid


def inlet_pressure_table1() -> float:
    """Load pressure [Pa] at the paper's 10 kN on Table 1's cylinder (D 63 mm, d 35 mm).

    Returns
    -------
    float
    """
    area = paper.annulus_area(paper.value("bore"), paper.value("rod"))
    return paper.value("max_load") / area


def table4_recomputed() -> dict[str, tuple[list[float], list[float], float]]:
    """Table 4 recomputed from Table 3's 16 runs: factor -> (K1-4, k1-4, R).

    Returns
    -------
    dict
    """
    out = {}
    for column, name in enumerate(paper.FACTOR_LETTERS):
        _, K, k, R = paper.range_analysis(paper.TABLE3, column)
        out[name] = (K, k, R)
    return out


def _table4_mismatches(rel: float = 2e-3) -> list[str]:
    """Cells of the printed Table 4 that Table 3 does not give (relative ``rel``)."""
    bad = []
    for name, (K, k, R) in table4_recomputed().items():
        pK, pk, pR = paper.TABLE4[name]
        cells = [(f"K{i + 1}", a, b) for i, (a, b) in enumerate(zip(pK, K, strict=True))]
        cells += [(f"k{i + 1}", a, b) for i, (a, b) in enumerate(zip(pk, k, strict=True))]
        cells += [("R", pR, R)]
        letter = paper.FACTOR_LETTERS[name]
        bad += [
            f"{letter} {cell} printed {a:.6g}, Table 3 gives {b:.6g}"
            for cell, a, b in cells
            if abs(a - b) > rel * max(abs(b), 1e-12)
        ]
    return bad


def eq16_hidden_range(inputs: int, outputs: int) -> dict[str, tuple[float, float]]:
    """Hidden-layer sizes Eq. 16 allows, as printed and in its common form.

    Parameters
    ----------
    inputs, outputs : int
        S and S_2 (the paper: 4 and 3).

    Returns
    -------
    dict
        ``printed``: ``sqrt(S + S_2 + a)`` for a = 1 and 10; ``common``:
        ``sqrt(S + S_2) + a`` for a = 1 and 10.
    """
    n = inputs + outputs
    return {
        "printed": (math.sqrt(n + 1), math.sqrt(n + 10)),
        "common": (math.sqrt(n) + 1, math.sqrt(n) + 10),
    }


def sensor_gain_with_g0() -> float:
    """Eq. 10's gain [V/N] with Table 1's 1000 kg range at standard gravity.

    Returns
    -------
    float
        ``10 V / (1000 kg x 9.80665 m/s^2)``.
    """
    return paper.value("sensor_output_range") / paper.value("sensor_range")


def valve_coefficient_ratio(p_s: float, p_L: float, x_v: float) -> tuple[float, float]:
    """Eq. 2 / Eq. 3 and Eq. 4's ``2 (p_s - p_L) / x_v`` at one operating point.

    Parameters
    ----------
    p_s, p_L : float
        Supply and load pressure [Pa] (``p_s > p_L``).
    x_v : float
        Spool opening [m] (> 0).

    Returns
    -------
    ratio, eq4 : float
        ``K_q / K_c`` from Eq. 2 and 3 (any C_d W and rho cancel) and Eq. 4's expression.
    """
    cdw, rho = 0.61 * 0.01, 870.0  # cancel in the ratio; any positive values do
    k_q = cdw * math.sqrt((p_s - p_L) / rho)
    k_c = cdw * x_v * math.sqrt((p_s - p_L) / rho) / (2.0 * (p_s - p_L))
    return k_q / k_c, 2.0 * (p_s - p_L) / x_v


# --------------------------------------------------------------------------- evidence
class Absent(Exception):
    """A check needs a stage result this run does not have."""


@dataclass
class Evidence:
    """What the checks read: each stage's results, and the sweep's per-force errors.

    Attributes
    ----------
    results : dict
        Stage name -> its results (None when it has not run).
    sweep : dict of str to numpy.ndarray
        The pressure sweep's ``pressures``, ``forces``, ``error/iae`` and ``unreachable``.
    """

    results: dict[str, dict | None]
    sweep: dict[str, np.ndarray]

    def r(self, stage: str) -> dict:
        """The stage's results.

        Parameters
        ----------
        stage : str
            The stage's name.

        Returns
        -------
        dict

        Raises
        ------
        Absent
            When the stage has not run.
        """
        got = self.results.get(stage)
        if not got:
            raise Absent(f"the {stage.replace('_', '-')} stage has not run")
        return got

    def array(self, name: str) -> np.ndarray:
        """A pressure-sweep dataset.

        Parameters
        ----------
        name : str
            Dataset name (``pressures``, ``forces``, ``error/iae``, ``unreachable``).

        Returns
        -------
        numpy.ndarray

        Raises
        ------
        Absent
            When the sweep's artefact is not available.
        """
        if name not in self.sweep:
            raise Absent("the pressure-sweep artefact is not available")
        return self.sweep[name]

    @classmethod
    def read(cls, output_dir: Path, sections: list[Any]) -> Evidence:
        """Gather the evidence from the report's sections (artefacts read once).

        Parameters
        ----------
        output_dir : pathlib.Path
            The run's output folder.
        sections : list of hydrocli.report.collect.StageSection
            The report's sections.

        Returns
        -------
        Evidence
        """
        from hydrocli import artefacts
        from hydrocli.errors import HydroError

        results = {s.name: s.results for s in sections}
        sweep: dict[str, np.ndarray] = {}
        for s in sections:
            if s.name == "pressure_sweep" and s.ran and s.artefact:
                try:
                    art = artefacts.read(Path(output_dir) / s.artefact, s.name)
                    for key in ("pressures", "forces", "error/iae", "unreachable"):
                        sweep[key] = np.asarray(art[key])
                except (HydroError, KeyError):
                    sweep = {}
        return cls(results, sweep)


@dataclass(frozen=True)
class ClaimRow:
    """One row of the claims table.

    Attributes
    ----------
    key : str
        The claim's key in :data:`hydrocli.paper.CLAIMS`.
    where : str
        Its place in the paper.
    claim : str
        The claim, quoted briefly.
    measured : str
        What this run measured ("—" for a claim checked on the paper's numbers alone).
    verdict : str
        One of :data:`VERDICTS`.
    reason : str
        Why, with the numbers computed.
    """

    key: str
    where: str
    claim: str
    measured: str
    verdict: str
    reason: str

    def as_dict(self) -> dict[str, str]:
        """The row as a plain dict (for JSON)."""
        return asdict(self)


Outcome = tuple[str, str, str]  # measured, verdict, reason
CHECKS: dict[str, Callable[[Evidence], Outcome]] = {}


def _check(fn: Callable[[Evidence], Outcome]) -> Callable[[Evidence], Outcome]:
    CHECKS[fn.__name__.removeprefix("_check_")] = fn
    return fn


def evaluate(ev: Evidence) -> list[ClaimRow]:
    """Every claim of the paper, checked against this run.

    Parameters
    ----------
    ev : Evidence
        The run's results.

    Returns
    -------
    list of ClaimRow
        In the paper's order.  A check whose stage has not run gives "not testable here"
        with the reason; a check that fails on odd results says so rather than failing the
        report.
    """
    rows = []
    for c in paper.CLAIMS:
        fn = CHECKS.get(c.check_name)
        if fn is None:
            out: Outcome = (DASH, UNTESTABLE, f"no check {c.check_name!r} (a bug)")
        else:
            try:
                out = fn(ev)
            except Absent as exc:
                out = (DASH, UNTESTABLE, str(exc))
            except (KeyError, IndexError, TypeError, ValueError, ZeroDivisionError) as exc:
                out = (DASH, UNTESTABLE, f"this run's results lack what the check needs ({exc})")
        rows.append(ClaimRow(c.key, c.where, c.quote, *out))
    return rows


def verdict_counts(rows: list[ClaimRow]) -> dict[str, int]:
    """How many rows carry each verdict (in :data:`VERDICTS` order, zeros left out).

    Parameters
    ----------
    rows : list of ClaimRow

    Returns
    -------
    dict of str to int
    """
    counts = {v: sum(1 for r in rows if r.verdict == v) for v in VERDICTS}
    return {v: n for v, n in counts.items() if n}


def misprint_rows() -> list[list[str]]:
    """The paper's misprints and slips as table rows: where, kind, printed, corrected, why.

    Returns
    -------
    list of list of str
    """
    from hydrocli.report.spec import fmt

    def show(v: Any, unit: str) -> str:
        if v is None:
            return "unknown"
        if isinstance(v, tuple) and v and all(isinstance(x, tuple) for x in v):
            return " / ".join(f"({fmt(x, 1.0, '.4g')})" for x in v)  # num / den
        if unit == "Pa":
            return fmt(v, MPa, ".4g", "MPa")
        return fmt(v, 1.0, ".4g", unit)

    return [
        [m.where, m.kind, show(m.printed, m.unit), show(m.corrected, m.unit), m.reason]
        for m in paper.MISPRINTS.values()
    ]


#: The claims table's files, written beside the report.
CSV_NAME = "claims.csv"
JSON_NAME = "claims.json"


def write(folder: Path, rows: list[ClaimRow]) -> tuple[Path, Path]:
    """Write ``claims.csv`` and ``claims.json`` into ``folder`` (atomically, reproducibly).

    Parameters
    ----------
    folder : pathlib.Path
        The report's folder.
    rows : list of ClaimRow

    Returns
    -------
    csv_path, json_path : pathlib.Path
    """
    from hydrocli import artefacts

    paths = (Path(folder) / CSV_NAME, Path(folder) / JSON_NAME)
    artefacts.write_text(paths[0], to_csv(rows))
    artefacts.write_text(paths[1], to_json(rows))
    return paths


_FIELDS = ("key", "where", "claim", "measured", "verdict", "reason")


def to_csv(rows: list[ClaimRow]) -> str:
    """The claims table as CSV (header row, one row per claim; ``\\n`` line ends).

    Parameters
    ----------
    rows : list of ClaimRow

    Returns
    -------
    str
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(_FIELDS)
    for r in rows:
        w.writerow([getattr(r, f) for f in _FIELDS])
    return buf.getvalue()


def to_json(rows: list[ClaimRow]) -> str:
    """The claims table as JSON (a list of objects; stable key order and spacing).

    Parameters
    ----------
    rows : list of ClaimRow

    Returns
    -------
    str
    """
    return json.dumps([r.as_dict() for r in rows], indent=1, ensure_ascii=False) + "\n"


# --------------------------------------------------------------------------- helpers
def _mpa(p: float) -> str:
    return f"{p * MPa:.3f} MPa"


def _within(ours: float, theirs: float, tol: float) -> str:
    return REPRODUCED if abs(ours - theirs) <= tol * abs(theirs) else DIFFERS


def _pct(ours: float, theirs: float) -> str:
    return f"{100 * (ours - theirs) / theirs:+.0f} %"


def _check_by_name(results: dict, name: str) -> dict:
    for c in results.get("checks") or []:
        if c.get("name") == name:
            return c
    raise KeyError(name)


def _sweep_iae(ev: Evidence) -> tuple[np.ndarray, np.ndarray]:
    r = ev.r("pressure_sweep")
    p = np.asarray(ev.array("pressures"), float)
    return p, np.asarray(r["summed_error"]["iae"], float)


def _variation(y: np.ndarray) -> float:
    """(max - min) / max of a column: how much the pressure changes it."""
    return float((np.max(y) - np.min(y)) / np.max(y)) if np.max(y) > 0 else 0.0


# --------------------------------------------------------------------------- design
@_check
def _check_design_requirements(ev: Evidence) -> Outcome:
    r = ev.r("sizing")
    load = r["max_load_pressure"] * r["annulus_area"]
    return (
        f"max load {load / 1e3:.3g} kN, stroke and rating from the manifest",
        UNTESTABLE,
        "design inputs: this run takes the manifest's requirements (the paper manifest states "
        "the paper's 6 MPa, 10 kN, 100 mm)",
    )


@_check
def _check_fig1_circuit(ev: Evidence) -> Outcome:
    return (
        DASH,
        UNTESTABLE,
        "a schematic; the simulator models the same circuit (fixed pump, relief valve, "
        "servo valve, symmetric cylinder, lines); the hydraulic lock and solenoid valve are "
        "not modelled",
    )


@_check
def _check_table1_components(ev: Evidence) -> Outcome:
    r = ev.r("sizing")
    checks = [c for c in r["checks"] if c["name"] != "load_pressure_within_2/3_supply"]
    failed = [c["name"] for c in checks if not c["passed"]]
    measured = f"{len(checks) - len(failed)} of {len(checks)} component checks pass"
    if failed:
        measured += f"; failed: {', '.join(failed)}"
    return (
        measured,
        REPRODUCED if not failed else DIFFERS,
        "this run's sizing checks Table 1's pump, motor, valve, relief and pipe against the "
        "requirements (the 2/3 rule is its own row)",
    )


@_check
def _check_load_pressure_rule(ev: Evidence) -> Outcome:
    r = ev.r("sizing")
    c = _check_by_name(r, "load_pressure_within_2/3_supply")
    p_l = inlet_pressure_table1()
    p_max = paper.value("max_working_pressure")
    ratio = paper.value("load_pressure_ratio")
    return (
        f"p_L = {_mpa(c['value'])} vs 2/3 p_s = {_mpa(c['limit'])}: "
        + ("passes" if c["passed"] else "fails"),
        SELF,
        f"with Table 1's cylinder the paper's 10 kN needs p_L = {_mpa(p_l)}, above 2/3 of "
        f"its own 6.375 MPa maximum ({_mpa(ratio * p_max)}) and of its 6 MPa rating "
        f"({_mpa(ratio * paper.value('rated_pressure'))}): the rule it states does not hold "
        "for the bench it builds",
    )


@_check
def _check_max_inlet_pressure(ev: Evidence) -> Outcome:
    r = ev.r("sizing")
    p_l = inlet_pressure_table1()
    rod = paper.implied_rod(paper.value("bore"), paper.value("max_load"), 4.25e6)
    return (
        f"{_mpa(r['max_load_pressure'])} (this run's sizing)",
        SELF,
        f"10 kN / (pi/4 (63^2 - 35^2) mm^2) = {_mpa(p_l)}, not 4.25 MPa; 4.25 MPa would need "
        f"d = {rod * 1e3:.1f} mm",
    )


@_check
def _check_max_working_pressure(ev: Evidence) -> Outcome:
    r = ev.r("sizing")
    ratio = paper.value("load_pressure_ratio")
    return (
        f"{_mpa(r['required_supply_pressure'])} (p_L / (2/3))",
        SELF,
        f"6.375 MPa = 4.25 MPa / (2/3) follows the printed inlet pressure; Table 1's cylinder "
        f"gives {_mpa(inlet_pressure_table1() / ratio)}",
    )


@_check
def _check_no_change_above_6375(ev: Evidence) -> Outcome:
    p, y = _sweep_iae(ev)
    edge = paper.value("no_change_above_pressure")
    below = np.nonzero(p <= edge * (1 + 1e-9))[0]
    above = np.nonzero(p > edge * (1 + 1e-9))[0]
    if below.size < 2:
        raise Absent("the sweep has fewer than two points up to 6.375 MPa")
    i0, i1 = below[0], below[-1]
    band = (y[i1] - y[i0]) / y[i0]
    last = (y[i1] - y[below[-2]]) / y[below[-2]]
    if above.size == 0:
        return (
            f"summed IAE still falls at the top: {100 * last:+.1f} % from "
            f"{_mpa(p[below[-2]])} to {_mpa(p[i1])} ({100 * band:+.0f} % over the sweep); "
            "no point above 6.375 MPa",
            UNTESTABLE,
            "this sweep stops at 6.375 MPa and its error is still falling there, so the data "
            "show no plateau; a sweep beyond 6.375 MPa (up to the relief valve's rating) "
            "would settle whether the error stops changing",
        )
    j = above[-1]
    change = (y[j] - y[i1]) / y[i1]
    flat = abs(change) <= 0.1 * abs(band)
    return (
        f"summed IAE {100 * change:+.1f} % from {_mpa(p[i1])} to {_mpa(p[j])}, "
        f"{100 * band:+.0f} % from {_mpa(p[i0])} to {_mpa(p[i1])}",
        REPRODUCED if flat else DIFFERS,
        "'no change' read as a change above 6.375 MPa of at most a tenth of the change below it",
    )


@_check
def _check_changes_in_band(ev: Evidence) -> Outcome:
    p, y = _sweep_iae(ev)
    lo, hi = paper.value("max_inlet_pressure"), paper.value("max_working_pressure")
    inside = (p >= lo * 0.99) & (p <= hi * 1.01)
    if inside.sum() < 2:
        raise Absent("the sweep has fewer than two points in 4.25-6.375 MPa")
    v = _variation(y[inside])
    return (
        f"summed IAE varies by {100 * v:.0f} % over {_mpa(p[inside][0])}-{_mpa(p[inside][-1])}",
        REPRODUCED if v >= 0.1 else DIFFERS,
        "'obvious changes' read as a variation of 10 % or more",
    )


# --------------------------------------------------------------------------- sweep
@_check
def _check_fig2_grid(ev: Evidence) -> Outcome:
    p = ev.array("pressures")
    same = p.size == len(paper.value("sweep_pressures")) and np.allclose(
        np.sort(p), np.sort(paper.value("sweep_pressures")), rtol=1e-6
    )
    return (
        f"{p.size} points, {_mpa(p.min())}-{_mpa(p.max())}",
        UNTESTABLE,
        "a setting: this run sweeps "
        + ("the paper's 11 points" if same else "the manifest's grid, not the paper's"),
    )


@_check
def _check_fig2_no_effect_below_2kN(ev: Evidence) -> Outcome:
    forces, e = ev.array("forces"), ev.array("error/iae")
    small = np.nonzero(np.abs(forces) <= paper.value("no_effect_below_force") * (1 + 1e-9))[0]
    if small.size == 0:
        raise Absent("this sweep has no step force of 2 kN or less")
    top = int(np.argmax(np.abs(forces)))
    low = {int(j): _variation(e[:, j]) for j in small}
    ref = _variation(e[:, top])
    worst = max(low.values())
    text = ", ".join(f"{100 * v:.0f} % at {forces[j] / 1e3:g} kN" for j, v in low.items())
    return (
        f"IAE varies over the sweep by {text}, against {100 * ref:.0f} % at "
        f"{forces[top] / 1e3:g} kN",
        REPRODUCED if worst <= ref / 3 else DIFFERS,
        "'almost no effect' read as a variation at most a third of that at the largest force",
    )


@_check
def _check_fig2_worst_at_lowest_pressure(ev: Evidence) -> Outcome:
    forces, e = ev.array("forces"), ev.array("error/iae")
    p, bad = ev.array("pressures"), ev.array("unreachable").astype(bool)
    big = np.nonzero(np.abs(forces) > paper.value("no_effect_below_force"))[0]
    if big.size == 0:
        raise Absent("this sweep has no step force above 2 kN")
    lowest = int(np.argmin(p))
    n = sum(int(np.argmax(e[:, j]) == lowest) for j in big)
    cells = [f"{forces[j] / 1e3:g} kN at {_mpa(p[i])}" for i, j in np.argwhere(bad)]
    return (
        f"error largest at the lowest pressure for {n} of {big.size} forces above 2 kN; "
        f"unreachable (F > A_p p_s): {', '.join(cells) or 'none'}",
        REPRODUCED if n == big.size else DIFFERS,
        "at the lowest supply the loop is slowest and the largest steps exceed A_p p_s: "
        "the paper's 'insufficient system pressure'",
    )


@_check
def _check_fig3_optimum(ev: Evidence) -> Outcome:
    r = ev.r("pressure_sweep")
    v = r.get("optimum_verdict") or {}
    p_opt = r["optimal_pressure"]
    ok = v.get("verdict") == "supported" and abs(p_opt - 5.58e6) <= 0.05 * 5.58e6
    return (
        f"{_mpa(p_opt)} (degree-{r['degree']} fit of summed {r['criterion']}; "
        f"{v.get('verdict', '?')})",
        REPRODUCED if ok else DIFFERS,
        f"{v.get('reason', r.get('note', ''))}; the paper gives neither its sums, its error "
        "measure nor the fit degree",
    )


@_check
def _check_fig3_polynomial_minimum(ev: Evidence) -> Outcome:
    from hydrocli.doe.optimum import judge_minimum
    from hydrocli.stages.pressure_sweep import fitted_minimum

    r = ev.r("pressure_sweep")
    p = np.asarray(ev.array("pressures"), float)
    late = np.asarray(r["summed_error"]["late_mean_abs"], float)
    parts = []
    for d in (2, 3):
        if d < p.size:
            f = fitted_minimum(p, late, d)
            v = judge_minimum(p, late, f["pressure"], 0.01 * float(np.max(late)))
            parts.append(f"degree-{d} minimum {_mpa(f['pressure'])} ({v.verdict})")
    flagged = [f"{d}: {f.get('minimum')}" for d, f in (r.get("fits") or {}).items()]
    return (
        f"late-window error {late[0]:.4g} N -> {late[-1]:.2g} N "
        f"({'monotone' if _monotone(late) else 'not monotone'}); "
        + "; ".join(parts)
        + f"; summed {r['criterion']} fits by degree: {', '.join(flagged)}",
        UNTESTABLE,
        "the paper publishes neither its 11 sums nor the degree, so its 5.58 MPa cannot be "
        "refitted; this run shows the pattern that makes such an optimum: data that fall "
        "monotonically, whose polynomial still has an interior minimum (flagged spurious)",
    )


def _monotone(y: np.ndarray) -> bool:
    d = np.diff(y)
    return bool(np.all(d <= 0) or np.all(d >= 0))


# --------------------------------------------------------------------------- model
@_check
def _check_fig4_control_scheme(ev: Evidence) -> Outcome:
    return (
        DASH,
        UNTESTABLE,
        "a diagram; this run's loop is the same: controller, amplifier, servo valve, "
        "cylinder, force sensor in the feedback",
    )


@_check
def _check_eq1_4_valve_coefficients(ev: Evidence) -> Outcome:
    ratio, eq4 = valve_coefficient_ratio(6.375e6, 2.0e6, 1e-4)
    return (
        DASH,
        REPRODUCED if math.isclose(ratio, eq4, rel_tol=1e-12) else SELF,
        f"consistent: Eq. 2 / Eq. 3 = {ratio:.6g} = 2 (p_s - p_L)/x_v = {eq4:.6g} (at "
        "6.375 MPa, 2 MPa, 0.1 mm); the simulator's valve is the square-root orifice these "
        "linearise",
    )


@_check
def _check_eq5_7_cylinder(ev: Evidence) -> Outcome:
    r = ev.r("sizing")
    return (
        f"omega_h = {r['omega_h']:.4g} rad/s without, {r['omega_h_with_load_spring']:.4g} "
        "rad/s with the load spring",
        UNTESTABLE,
        "standard continuity and force balance; the simulator is built on them, so this run "
        "cannot test them (the identification row tests the structure they give)",
    )


def _conv(r: dict) -> str:
    return str(r["initial"])


@_check
def _check_eq8_cylinder_tf(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    conv = _conv(r)
    ours = r["fit_percent_final"]["validation"][conv]
    plain = r["fit_percent"]["plain_tf"]["validation"][conv]
    return (
        f"structured model (omega_m, omega_r, omega_h pair) validation fit {ours:.1f} %, "
        f"unstructured TF of the same orders {plain:.1f} %",
        REPRODUCED if ours >= plain - 5.0 else DIFFERS,
        "the structure is reproduced if it fits within 5 points of an unstructured model; "
        "its gain K_sv/(A_p K_ce) is not Eq. 12's K_sv K_q A_p/K_ce (they differ by the "
        "factor K_q A_p^2)",
    )


@_check
def _check_eq9_valve_gain(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    tau = float(r.get("valve_time_constant") or 0.0)
    w_h = float(r["model"]["omega_h"])
    if tau <= 0:
        return ("pure gain (valve time constant 0)", UNTESTABLE, "this run uses Eq. 9 as given")
    return (
        f"valve lag {tau * 1e3:.3g} ms: corner {1 / tau:.4g} rad/s = {1 / tau / w_h:.2g} x omega_h",
        UNTESTABLE,
        "the valve's dynamics are the bench's (here an assumption); a corner only "
        f"{1 / tau / w_h:.2g} x omega_h is not 'much larger' -- this run models the lag",
    )


@_check
def _check_eq10_sensor_gain(ev: Evidence) -> Outcome:
    r = ev.r("sizing")
    g0 = sensor_gain_with_g0()
    printed = paper.value("sensor_gain")
    return (
        f"{r['sensor_gain'] * 1e3:.4g} mV/N (the manifest's 10 kN range)",
        SELF,
        f"convention: Table 1's range is 1000 kg = {paper.value('sensor_range') / 1e3:.4g} kN; "
        f"Eq. 10 divides by 10 000 N (g = 10 m/s^2); with g = {paper.G0} it is "
        f"{g0 * 1e3:.4g} mV/N ({_pct(g0, printed)}); this run's value equals Eq. 10 by "
        "construction",
    )


@_check
def _check_eq11_amplifier_gain(ev: Evidence) -> Outcome:
    r = ev.r("sizing")
    k = paper.value("amplifier_max_current") / paper.value("amplifier_supply_voltage")
    return (
        f"{r['amplifier_gain'] * 1e3:.4g} mA/V (the manifest's)",
        UNTESTABLE,
        f"convention: 810 mA / 24 V = {k * 1e3:.4g} mA/V divides the maximum current by the "
        "amplifier's supply voltage, not by its input span (not given); this run takes the "
        "manifest's gain, equal by construction, so it cannot test it",
    )


@_check
def _check_eq12_13_system_model(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    m = r["model"]
    gain = m["K_a"] * m["K_sv"] * m["K_q"] / m["K_ce"] * m["A_p"] * m["K_fF"]
    ok = math.isclose(gain, r["dc_gain"], rel_tol=1e-3)
    return (
        f"K_a K_sv K_q/K_ce A_p K_fF = {gain:.4g} from this run's parameters; identified "
        f"DC gain {r['dc_gain']:.4g}",
        REPRODUCED if ok else DIFFERS,
        "Eq. 12's gain and structure are this run's model "
        f"({r.get('structure', 'Eq. 13')}): the gains multiply as printed",
    )


# --------------------------------------------------------------------------- orthogonal
def _misprint_outcome(key: str, measured: str) -> Outcome:
    m = paper.misprint(key)
    return measured, SELF, m.reason


@_check
def _check_table2_levels(ev: Evidence) -> Outcome:
    r = ev.r("orthogonal")
    levels = r["factors"].get("omega_h", {}).get("levels")
    shown = ", ".join(f"{v:.4g}" for v in levels) if levels else "omega_h not a factor"
    return _misprint_outcome("table2_E_level4", f"omega_h levels {shown}")


@_check
def _check_table3_array(ev: Evidence) -> Outcome:
    from hydrocli import doe

    r = ev.r("orthogonal")
    idx = np.array(
        [
            [sorted({x.levels[c] for x in paper.TABLE3}).index(run.levels[c]) for c in range(5)]
            for run in paper.TABLE3
        ]
    )
    orth = doe.is_orthogonal(idx)
    smallest = doe.smallest_fitting([4] * 5).name
    return (
        f"this run: {r['array']}, {r['runs']} runs",
        REPRODUCED if orth and smallest == paper.value("orthogonal_array") else SELF,
        f"Table 3's level columns are {'' if orth else 'not '}orthogonal, and the smallest "
        f"array for five 4-level factors is {smallest}",
    )


@_check
def _check_table3_D_levels(ev: Evidence) -> Outcome:
    return _misprint_outcome("table3_D_levels", DASH)


@_check
def _check_table4_recomputed(ev: Evidence) -> Outcome:
    bad = _table4_mismatches()
    return (
        DASH,
        SELF if bad else REPRODUCED,
        ("recomputed from Table 3: " + "; ".join(bad) + "; every other cell agrees")
        if bad
        else "every cell agrees with Table 3",
    )


@_check
def _check_table4_text_ranking(ev: Evidence) -> Outcome:
    r = ev.r("orthogonal")
    printed = sorted(paper.TABLE4, key=lambda n: -paper.TABLE4[n][2])
    recomputed = table4_recomputed()
    again = sorted(recomputed, key=lambda n: -recomputed[n][2])
    return (
        f"this run's ranking by {r['rank_by']}: {' > '.join(r['ranking'])}",
        SELF,
        f"Table 4's R ranks {' > '.join(printed)} (recomputed: {' > '.join(again)}): its two "
        f"largest are {printed[0]} and {printed[1]}, and omega_h has the smallest R, yet the "
        "text names the flow gain and omega_h",
    )


@_check
def _check_identified_parameters(ev: Evidence) -> Outcome:
    r = ev.r("orthogonal")
    sel = list(r["selected"])
    want = set(paper.value("identified_parameters"))
    skipped = r.get("not_selected_confounded") or []
    return (
        f"selected {', '.join(sel)}"
        + (f" ({', '.join(skipped)} skipped: confounded)" if skipped else ""),
        REPRODUCED if set(sel) == want else DIFFERS,
        f"this run ranks {' > '.join(r['ranking'])} on its own plant and levels; a gain "
        "parameter that enters Eq. 12 only through the DC gain is confounded with the one "
        "already selected",
    )


@_check
def _check_overshoot_as_index(ev: Evidence) -> Outcome:
    r = ev.r("orthogonal")
    return (
        f"ranked by {r['rank_by']}",
        UNTESTABLE,
        "a method choice: the paper does not show that overshoot measures model accuracy; "
        "this run ranks by it as the paper does",
    )


# --------------------------------------------------------------------------- identification
@_check
def _check_fig5_procedure(ev: Evidence) -> Outcome:
    return (
        DASH,
        UNTESTABLE,
        "a flowchart; this run follows it (orthogonal test, data, estimation, validation)",
    )


@_check
def _check_eq14_order(ev: Evidence) -> Outcome:
    num, den = paper.expand_eq14(paper.value("K_q"), paper.value("omega_r"))
    return (
        DASH,
        SELF,
        f"Eq. 14's denominator is of degree {len(den) - 1} in s and its numerator of degree "
        f"{len(num) - 1}: third order, not fifth",
    )


@_check
def _check_eq14_hydraulic_pair(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    a, b, _ = paper.EQ14_HYDRAULIC
    w_h = 1 / math.sqrt(a)
    xi = b * w_h / 2
    return (
        f"omega_h {r['model']['omega_h']:.4g} rad/s, xi_h {r['model']['xi_h']:.3g}",
        UNTESTABLE,
        f"Eq. 14 gives omega_h = sqrt(59536) = {w_h:.4g} rad/s, xi_h = 1.64e-3 x {w_h:.4g} / 2 "
        f"= {xi:.3g}; the paper manifest's load mass and damping were chosen to put this "
        "run's pair there, so agreement is by construction",
    )


@_check
def _check_eq14_omega_m(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    ours = r["model"]["omega_m"]
    return (
        f"omega_m {ours:.4g} rad/s",
        DIFFERS,
        f"Eq. 14's numerator 107.74 s^2 + 8.62e4 puts omega_m = sqrt(8.62e4/107.74) = "
        f"{eq14_omega_m():.4g} rad/s; this run's follows from its load spring and mass",
    )


def _coeffs(c: tuple[float, ...]) -> str:
    return ", ".join(f"{x:.3g}" for x in c)


@_check
def _check_eq15_expansion(ev: Evidence) -> Outcome:
    num14, den14 = paper.expand_eq14(paper.value("K_q"), paper.value("omega_r"))
    return (
        DASH,
        SELF,
        f"Eq. 14 at K_q = 3.78e-5, omega_r = 0.277 expands to numerator ({_coeffs(num14)}) "
        f"over ({_coeffs(den14)}); Eq. 15 prints ({_coeffs(paper.EQ15_NUMERATOR)}) over "
        f"({_coeffs(paper.EQ15_DENOMINATOR)}): the s coefficient would be "
        f"1.64e-3 + 1/0.277 = {den14[2]:.3g}, not 1.64e-3; Eq. 15's zeros put omega_m at "
        f"{eq15_omega_m():.3g} rad/s, Eq. 14's at {eq14_omega_m():.3g}",
    )


def _poles(p: np.ndarray) -> str:
    def one(z: complex) -> str:
        if abs(z.imag) < 1e-9 * max(1.0, abs(z)):
            return f"{z.real:.3g}"
        return f"{z.real:.3g}{z.imag:+.3g}j"

    return ", ".join(one(z) for z in p if z.imag >= -1e-12 * max(1.0, abs(z)))


@_check
def _check_eq15_poles(ev: Evidence) -> Outcome:
    r = ev.results.get("identify") or {}
    poles = ((r.get("model") or {}).get("omega_r"),)
    measured = f"this run's real pole -{poles[0]:.3g} rad/s" if poles[0] else DASH
    return (
        measured,
        SELF,
        f"poles of Eq. 15 as printed: {_poles(eq15_poles())} (and conjugates); of Eq. 14's "
        f"own structure at omega_r = 0.277: {_poles(eq14_poles())} rad/s",
    )


@_check
def _check_eq15_dc_gain(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    ours = r["dc_gain"]
    return (
        f"identified DC gain {ours:.3g} ({_pct(ours, eq15_dc_gain())})",
        _within(ours, eq15_dc_gain(), 0.05),
        f"Eq. 15's 3.26 agrees with Eq. 14's K_q x 8.62e4 = {eq14_dc_gain():.4g}; this run's "
        "is K_a K_sv K_q A_p K_fF / K_ce of its own bench",
    )


@_check
def _check_fig6_8_data(ev: Evidence) -> Outcome:
    r = ev.r("datagen")
    x = r.get("excitation") or {}
    return (
        f"{x.get('n_steps', '?')} random steps in {r['duration']:g} s, "
        f"{x.get('low', 0) / 1e3:g}-{x.get('high', 0) / 1e3:g} kN, "
        f"sampled at {r['sample_time']:g} s",
        UNTESTABLE,
        "settings: the manifest's choice (the paper manifest takes the paper's)",
    )


def _fit_outcome(ev: Evidence, value: float, ref_key: str, what: str) -> Outcome:
    ref = paper.value(ref_key)
    return (
        f"{value:.1f} % ({what})",
        _within(value, ref, 0.1),
        "fit = 100 (1 - |y - y_hat| / |y - mean y|); paper: AMESim data, initial-state "
        "convention not stated; within 10 % counts as reproduced",
    )


@_check
def _check_fig9_fit(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    v = r["fit_percent"]["raw_oe_nls"]["raw_full"][_conv(r)]
    return _fit_outcome(ev, v, "fit_before_percent", "whole record, no preprocessing")


@_check
def _check_fig10_windows(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    pre = r["preprocessing"]
    e, v = pre["estimation"], pre["validation"]
    return (
        f"estimation {e['start_s']:g}-{e['stop_s']:g} s, validation {v['start_s']:g}-"
        f"{v['stop_s']:g} s",
        UNTESTABLE,
        "settings: the manifest's choice",
    )


@_check
def _check_fig11_fit(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    v = r["fit_percent_final"]["validation"][_conv(r)]
    return _fit_outcome(ev, v, "fit_after_percent", "validation window")


@_check
def _check_fig11_parameters(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    pars = ", ".join(f"{k} = {v:.3g}" for k, v in r["parameters"].items())
    return (
        pars,
        UNTESTABLE,
        "units unstated: the paper's K_q multiplies its own normalised numerator, and its "
        "'stiffness damping ratio' 0.277 enters Eq. 14 as a pole frequency s/omega_r",
    )


@_check
def _check_accurate_model(ev: Evidence) -> Outcome:
    r = ev.r("identify")
    v = r["fit_percent_final"]["validation"][_conv(r)]
    return (
        f"validation fit {v:.1f} %",
        REPRODUCED if v >= 60.0 else DIFFERS,
        "'accurate' read as a validation fit of 60 % or more (the paper: 78.4 %)",
    )


# --------------------------------------------------------------------------- control
def _first(r: dict) -> str:
    return str(r["scenario_order"][0])


def _step(r: dict, ctrl: str) -> dict:
    segs = r["metrics"][_first(r)][ctrl]
    return segs.get("step") or next(iter(segs.values()))


@_check
def _check_fig12_pid(ev: Evidence) -> Outcome:
    r = ev.r("tune")
    s = _step(r, "pid")
    return (
        f"settling {s['settling_time_2']:.3g} s (2 %), overshoot {s['overshoot']:.3g} %",
        _within(s["settling_time_2"], paper.value("pid_settling_time"), 0.15),
        "same per-sample gains on this run's identified model; the paper's sample time and "
        "settling band are not stated",
    )


@_check
def _check_fig13_scheme(ev: Evidence) -> Outcome:
    ev.r("tune")
    return (
        "inputs u_i, u_f, u_g, u(k-1)",
        UNTESTABLE,
        "a diagram; this run's BP-PID takes the same four inputs",
    )


@_check
def _check_eq16_hidden_neurons(ev: Evidence) -> Outcome:
    n_in, n_out = paper.value("bppid_inputs"), paper.value("bppid_outputs")
    rng = eq16_hidden_range(n_in, n_out)
    lo, hi = rng["printed"]
    clo, chi = rng["common"]
    hidden = paper.value("bppid_hidden")
    return (
        DASH,
        SELF if not lo <= hidden <= math.ceil(hi) else REPRODUCED,
        f"as printed, sqrt({n_in} + {n_out} + (1~10)) = {lo:.2f}-{hi:.2f}, which does not "
        f"admit {hidden}; the usual form sqrt(S + S_2) + (1~10) = {clo:.2f}-{chi:.2f} does",
    )


@_check
def _check_eq17_18_activations(ev: Evidence) -> Outcome:
    return (
        "tanh hidden, logistic output",
        UNTESTABLE,
        "definitions; this run's BP-PID uses them",
    )


@_check
def _check_eq19_pid_law(ev: Evidence) -> Outcome:
    return (
        "incremental PID, per-sample gains",
        UNTESTABLE,
        "a definition; this run's PID is this incremental form (so Kp, Ki, Kd are "
        "per-sample gains at a sample time the paper does not give)",
    )


@_check
def _check_eq20_24_learning(ev: Evidence) -> Outcome:
    return (
        DASH,
        UNTESTABLE,
        "definitions; Eq. 23-24 leave the plant sensitivity dW/du and the learning rate "
        "open, so the network's trajectory cannot be reproduced",
    )


@_check
def _check_fig15_gains(ev: Evidence) -> Outcome:
    r = ev.r("tune")
    ours = r["controllers"]["bppid"]["final_gains"]
    theirs = paper.value("bppid_final_gains")
    ok = all(abs(a - b) <= 0.15 * b for a, b in zip(ours, theirs, strict=True))
    return (
        "Kp, Ki, Kd = " + ", ".join(f"{g:.3g}" for g in ours),
        REPRODUCED if ok else DIFFERS,
        "the paper gives neither the initial weights, learning rate, gain ranges nor its "
        "sample time",
    )


@_check
def _check_fig16_settling(ev: Evidence) -> Outcome:
    r = ev.r("tune")
    s = _step(r, "bppid")["settling_time_2"]
    return (
        f"{s:.3g} s (2 %)",
        _within(s, paper.value("bppid_settling_time"), 0.15),
        "online learning from seeded weights on this run's model",
    )


@_check
def _check_fig16_overshoot(ev: Evidence) -> Outcome:
    r = ev.r("tune")
    pid, bp = _step(r, "pid")["overshoot"], _step(r, "bppid")["overshoot"]
    cut = (pid - bp) / pid if pid > 0 else 0.0
    return (
        f"overshoot PID {pid:.3g} %, BP-PID {bp:.3g} % ({100 * cut:.0f} % lower)",
        REPRODUCED if cut < 1 / 3 else DIFFERS,
        "'not significantly reduced' read as less than a third lower",
    )


@_check
def _check_fig16_shortened(ev: Evidence) -> Outcome:
    t_pid, t_bp = paper.value("pid_settling_time"), paper.value("bppid_settling_time")
    r = ev.results.get("tune")
    measured = DASH
    if r:
        d = _step(r, "pid")["settling_time_2"] - _step(r, "bppid")["settling_time_2"]
        measured = f"this run: {d:.3g} s shorter"
    return (
        measured,
        SELF,
        f"{t_pid:g} s - {t_bp:g} s = {t_pid - t_bp:.2f} s, not "
        f"{paper.value('bppid_settling_reduction'):g} s",
    )


@_check
def _check_improvement_96(ev: Evidence) -> Outcome:
    r = ev.results.get("tune")
    measured = DASH
    if r:
        pid, bp = _step(r, "pid")["settling_time_2"], _step(r, "bppid")["settling_time_2"]
        measured = f"this run: {100 * (pid - bp) / pid:.0f} %"
    return (
        measured,
        SELF,
        f"(0.9 - 0.02) / 0.9 = {improvement_percent():.1f} %, not 96 %",
    )


@_check
def _check_adaptive_control(ev: Evidence) -> Outcome:
    r = ev.r("tune")
    learn = r["bppid_learning"]
    key = "plant_change" if "plant_change" in learn else next(iter(learn))
    gain = learn[key]["improvement_percent"]
    return (
        f"{key}: learning lowers the IAE by {gain:.3g} % against the same network frozen",
        REPRODUCED if gain > 0 else DIFFERS,
        "adaptation read as online learning doing better than the same network with "
        "learning off when the plant changes; "
        + str((r.get("robustness") or {}).get("verdict", "")),
    )


# --------------------------------------------------------------------------- experiment
@_check
def _check_fig17_bench(ev: Evidence) -> Outcome:
    r = ev.r("bench")
    return (
        f"target: {r.get('target', '?')}",
        UNTESTABLE,
        "a photograph; this run's bench is " + str(r.get("identity", "its target")),
    )


def _bench(r: dict, ctrl: str) -> dict:
    return r["controllers"][ctrl]["step"]


@_check
def _check_fig18_pid(ev: Evidence) -> Outcome:
    r = ev.r("bench")
    s = _bench(r, "pid")
    return (
        f"settling {s['settling_time_2']:.3g} s (2 %), overshoot {s['overshoot']:.3g} %",
        _within(s["settling_time_2"], paper.value("bench_pid_settling_time"), 0.15),
        "this run's bench is the simulator or a DAQ; the paper's settling criterion is not stated",
    )


@_check
def _check_fig18_bppid(ev: Evidence) -> Outcome:
    r = ev.r("bench")
    s, pid = _bench(r, "bppid"), _bench(r, "pid")
    lower = s["overshoot"] < pid["overshoot"]
    return (
        f"settling {s['settling_time_2']:.3g} s, overshoot {s['overshoot']:.3g} % (PID "
        f"{pid['overshoot']:.3g} %)",
        _within(s["settling_time_2"], paper.value("bench_bppid_settling_time"), 0.15),
        "overshoot " + ("lower than PID's, as the paper says" if lower else "not lower than PID's"),
    )


@_check
def _check_fig19_reference(ev: Evidence) -> Outcome:
    return (
        DASH,
        SELF,
        "the text cites Figure 19, but the paper's last figure is Fig. 18, whose caption "
        "covers both controllers",
    )
