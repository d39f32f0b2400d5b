"""The bench's section of the report: the target, each controller's step on it, and tune's
prediction beside it."""

from __future__ import annotations

from typing import Any

from hydrocli.rows import DASH, Row, StageReport, Table, fmt, nested_table, rows_table

__all__ = ["REPORT", "settling"]


def settling(controller: str) -> Any:
    """The controller's 2 % settling time on the profile's first step [s]."""
    return lambda r: r["controllers"][controller]["step"]["settling_time_2"]


def _value(metric: str, v: object) -> str:
    """A number; an undefined settling time reads "not settled"."""
    if metric == "settling" and (v is None or v != v):
        return "not settled"
    return fmt(v)


_VERSUS_NOTE = (
    "tune's prediction: the same controller, from rest, on tune's model and on the bench's "
    "linearisation at the step's load, same profile and sample time; difference = bench - "
    "predicted; the bench's checks allow stages.bench.settling_tolerance, "
    "overshoot_tolerance and iae_tolerance"
)
_VERSUS_UNITS = {"settling": "s", "overshoot": "%", "iae": "N·s"}


def versus_table(r: dict) -> Table | None:
    """Tune's prediction beside the bench per controller (None: no tune artefact was read)."""
    rows = r.get("versus")
    if not isinstance(rows, list) or not rows:
        return None
    verdict = {c.get("name"): c.get("passed") for c in r.get("checks") or []}
    out = []
    for v in rows:
        unit = _VERSUS_UNITS.get(v.get("metric", ""), v.get("unit", ""))
        band = v.get("band")
        what = v.get("metric", "")
        if what == "settling" and isinstance(band, int | float):
            what = f"settling ({100 * band:.3g} % band)"
        ok = verdict.get(f"{v.get('controller')}_{v.get('metric')}_vs_tune")
        out.append(
            [
                str(v.get("controller", "")),
                f"{what} [{unit}]",
                _value(v.get("metric", ""), v.get("predicted")),
                _value(v.get("metric", ""), v.get("linearised")),
                _value(v.get("metric", ""), v.get("bench")),
                fmt(v.get("difference")),
                DASH if ok is None else ("passed" if ok else "FAILED"),
            ]
        )
    header = ["controller", "metric", "tune's model", "linearisation", "bench", "difference",
              "check"]  # fmt: skip
    return Table("Tune's prediction beside the bench (first step)", header, out, _VERSUS_NOTE)


REPORT = StageReport(
    "Bench validation",
    rows=(
        Row("target", "target"),
        Row("identity", "device"),
        Row("rate", "loop rate", "Hz"),
        Row("samples_per_run", "samples per controller"),
        Row(settling("pid"), "PID settling (first step, 2 %)", "s", 1.0, ".3g"),
        Row(settling("bppid"), "BP-PID settling (first step, 2 %)", "s", 1.0, ".3g"),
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
