"""The tuning's section of the report: the controllers, their step metrics and margins, the
BP-PID's credit and learning, the loop checks and the robustness over drawn plants."""

from __future__ import annotations

from typing import Any

from hydrocli.rows import Row, StageReport, Table, fmt, nested_table, rows_table

__all__ = ["REPORT", "step"]


def _first_scenario(r: dict) -> str:
    # scenario_order keeps the manifest's order; metrics, a JSON object, does not
    return str(r["scenario_order"][0])


def step(controller: str, metric: str = "settling_time_2") -> Any:
    """A metric of the first scenario's step segment for one controller."""

    def get(r: dict) -> Any:
        segs = r["metrics"][_first_scenario(r)][controller]
        return (segs.get("step") or next(iter(segs.values())))[metric]

    return get


def loop_table(r: dict) -> Table | None:
    """Tune's loop checks per controller and plant: slowest settling, least margins."""
    loop = r.get("loop")
    if not isinstance(loop, dict) or not loop.get("controllers"):
        return None
    lim = loop.get("limits") or {}
    out = []
    order = [n for n in r.get("controller_order") or [] if n in loop["controllers"]]
    for name in order or list(loop["controllers"]):
        e = loop["controllers"][name]
        for plant in ("model", "linearised"):
            if plant not in e:
                continue
            settle = [x for x in (e[plant].get("settling") or {}).values()]
            slow = max((x for x in settle if x == x), default=None) if settle else None
            m = e[plant].get("margins") or {}
            out.append(
                [
                    name,
                    "tune's model" if plant == "model" else "linearisation at each load",
                    "not settled" if settle and any(x != x for x in settle) else fmt(slow),
                    fmt(m.get("gain_margin_db")),
                    fmt(m.get("phase_margin_deg")),
                    fmt(e.get("noise_gain")) if plant == "model" else "",
                    fmt(e.get("effort")) if plant == "model" else "",
                ]
            )
    header = [
        "controller",
        "plant",
        f"slowest settling [s] (<= {fmt(lim.get('settling_time_max'))})",
        f"least gain margin [dB] (>= {fmt(lim.get('gain_margin_min'))})",
        f"least phase margin [°] (>= {fmt(lim.get('phase_margin_min'))})",
        f"noise gain [V/V] (<= {fmt(lim.get('noise_gain_max'))})",
        f"peak |u| [V] (<= {fmt(lim.get('effort_max'))})",
    ]
    note = (
        "every scenario; a BP-PID's margins are the fixed PID's at the gains it holds (initial, "
        "exported, each scenario's final and most aggressive); "
        f"settling limit: {lim.get('settling_time_max_basis', '')}"
    )
    return Table("Tune's loop checks", header, out, note)


REPORT = StageReport(
    "Controller tuning",
    rows=(
        Row("model.source", "plant model"),
        Row("sample_time", "sample time", "s"),
        Row("controller.summary", "the study's PID: where it comes from, its margins"),
        Row("controller_order", "controllers"),
        Row("headline", "BP-PID credit (initial gains vs learning)"),
        Row(step("pid"), "PID settling time (2 %)", "s", 1.0, ".3g"),
        Row(step("optimised"), "optimised PID settling time (2 %)", "s", 1.0, ".3g"),
        Row(step("bppid"), "BP-PID settling time (2 %)", "s", 1.0, ".3g"),
        Row(step("pid", "overshoot"), "PID overshoot", "%", 1.0, ".3g"),
        Row(step("optimised", "overshoot"), "optimised PID overshoot", "%", 1.0, ".3g"),
        Row(step("bppid", "overshoot"), "BP-PID overshoot", "%", 1.0, ".3g"),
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
