"""The report's tables of the loop: tune's checks of its loops and its prediction beside the
bench (first step), with the units and limits in the headers."""

from __future__ import annotations

from hydrocli.report.spec import DASH, Table, fmt

__all__ = ["versus_table", "loop_table"]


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
    """Tune's prediction beside the bench: settling, overshoot and IAE per controller.

    Parameters
    ----------
    r : dict
        The bench's results (``versus``, ``checks``).

    Returns
    -------
    Table or None
        None without a prediction (no tune artefact was read).
    """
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


def loop_table(r: dict) -> Table | None:
    """Tune's loop checks per controller and plant: slowest settling, least margins.

    Parameters
    ----------
    r : dict
        The tune stage's results (``loop``, ``controller_order``).

    Returns
    -------
    Table or None
        None for results without ``loop``.
    """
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
