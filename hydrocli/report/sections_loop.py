"""The report's sections of the loop stages: data generation, identification, tuning, bench."""

from __future__ import annotations

from typing import Any

from hydrocli import paper
from hydrocli.report.loop_tables import loop_table, versus_table
from hydrocli.report.spec import PaperRow, Row, StageSpec, Table, fmt, lookup
from hydrocli.report.tables import nested_table, rows_table
from hydrocli.stages.orthogonal.params import UNITS as PARAMETER_UNITS

__all__ = ["DATAGEN", "IDENTIFY", "TUNE", "BENCH"]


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
        Row("controller.summary", "the study's PID: where it comes from, its margins"),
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
            note="the study's PID: the manifest's gains, or designed from the bench",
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
