"""The report's overview: one verdict, every failed check as a warning, the study's chain.

The verdict is green ("all checks passed") only when every stage of the manifest ran and no
check of any stage failed; each failed check becomes a warning naming the stage, the check,
its number and its threshold, and the stage's own one-line message (the stages build their
checks with :func:`hydrocli.outputs.check`).  The chain shows how the study's operating point
flowed: the pressure sweep's optimum, its verdict and the pressure it passed on, then the
supply pressure each later stage ran at and where that came from.

Both renderers (:mod:`.html`, :mod:`.markdown`) use these rows; nothing here formats HTML.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from hydrocli.outputs import CAUSES
from hydrocli.report.collect import StageSection

__all__ = [
    "PASSED",
    "FAILED",
    "INCOMPLETE",
    "stage_warnings",
    "CheckWarning",
    "Verdict",
    "warnings",
    "by_cause",
    "settings",
    "verdict",
    "chain",
    "show_value",
    "why",
]

PASSED, FAILED, INCOMPLETE = "all checks passed", "checks failed", "incomplete"

#: SI unit -> (scale, unit shown) for check values.
_SHOWN = {
    "Pa": (1e-6, "MPa"),
    "m^3/s": (6e4, "L/min"),
    "N": (1e-3, "kN"),
    "W": (1e-3, "kW"),
    "m": (1e3, "mm"),
}


def show_value(value: Any, unit: str) -> str:
    """A check's number in the unit a reader expects (MPa, L/min, kN, kW, mm)."""
    if value is None:
        return "not finite"
    if not isinstance(value, int | float):
        return str(value)
    scale, shown = _SHOWN.get(unit, (1.0, unit))
    return f"{value * scale:.4g} {shown}".strip()


def _with_unit(value: Any, unit: str) -> str:
    """:func:`show_value`, saying so when the stage gave the number no unit."""
    text = show_value(value, unit)
    return text if unit or value is None else f"{text} [no unit stated]"


def why(s: StageSection) -> str:
    """The overview's "why" for a stage: why it is in its state, and what its checks found."""
    if not s.ran:
        return s.reason or "no artefact"
    checks = _checks(s)
    failed = [str(c.get("name", "")) for c in checks if not c.get("passed")]
    state = (
        "artefact matches the manifest, its inputs and the code"
        if s.state == "up-to-date"
        else s.reason or s.state
    )
    if not checks:
        return f"{state}; the stage has no checks"
    if not failed:
        return f"{state}; all {len(checks)} checks passed"
    named = ", ".join(failed[:4]) + (f" and {len(failed) - 4} more" if len(failed) > 4 else "")
    return f"{state}; {len(failed)} of {len(checks)} checks failed: {named}"


@dataclass(frozen=True)
class CheckWarning:
    """One failed check of one stage: its number and limit (with the comparison) formatted
    with units, the stage's one line on it, and its cause (:data:`hydrocli.outputs.CAUSES`)."""

    stage: str
    check: str
    value: str
    threshold: str
    message: str
    cause: str = "undeclared"

    def row(self) -> list[str]:
        """The warning as table cells: stage, check, value, threshold, message."""
        return [self.stage, self.check, self.value, self.threshold, self.message]


@dataclass(frozen=True)
class Verdict:
    """The overview's verdict: :data:`PASSED`, :data:`FAILED` or :data:`INCOMPLETE`, and one
    sentence (how many checks of how many stages, what is missing)."""

    state: str
    text: str

    @property
    def green(self) -> bool:
        """True only when every stage ran and every check passed."""
        return self.state == PASSED


def _checks(s: StageSection) -> list[dict[str, Any]]:
    checks = (s.results or {}).get("checks")
    return [c for c in checks if isinstance(c, dict)] if isinstance(checks, list) else []


def warnings(sections: Sequence[StageSection]) -> list[CheckWarning]:
    """Every failed check of every stage that ran, in pipeline order.

    A stage that lists a name in ``checks_failed`` without a matching check still gets a
    warning (its number unknown).
    """
    out = []
    for s in sections:
        if not s.ran:
            continue
        checks = _checks(s)
        named = {c.get("name") for c in checks}
        for c in checks:
            if c.get("passed"):
                continue
            unit = str(c.get("unit", ""))
            out.append(
                CheckWarning(
                    s.cli,
                    str(c.get("name", "")),
                    _with_unit(c.get("value"), unit),
                    f"{c.get('kind', '')} {_with_unit(c.get('limit'), unit)}".strip(),
                    str(c.get("message", "")),
                    str(c.get("cause") or "undeclared"),
                )
            )
        for name in (s.results or {}).get("checks_failed") or []:
            if name not in named:
                out.append(
                    CheckWarning(s.cli, str(name), "?", "?", "listed as failed", "software failure")
                )
    return out


def by_cause(found: Sequence[CheckWarning]) -> list[tuple[str, str, list[CheckWarning]]]:
    """Failed checks as (cause, what it means, warnings), in the order of
    :data:`hydrocli.outputs.CAUSES`; an undeclared cause comes last."""
    order = [*CAUSES, "undeclared"]
    groups: dict[str, list[CheckWarning]] = {}
    for w in found:
        groups.setdefault(w.cause if w.cause in CAUSES else "undeclared", []).append(w)
    meaning = {**CAUSES, "undeclared": "a check whose stage declares no cause for it"}
    return [(c, meaning[c], groups[c]) for c in order if c in groups]


def _counts(found: Sequence[CheckWarning]) -> str:
    return ", ".join(f"{len(ws)} {c}" for c, _, ws in by_cause(found))


def settings(sections: Sequence[StageSection]) -> list[list[str]]:
    """What the study did that a reader must know to read its numbers: the orthogonal test's
    automatic spread shrink, the spreads the robustness drew from, the controllers' noise
    gains.
    """
    rows = []
    for s in sections:
        r = s.results or {}
        if not s.ran:
            continue
        spread = r.get("spread")
        if s.name == "orthogonal" and isinstance(spread, dict) and spread.get("used") is not None:
            used, asked = spread.get("used"), spread.get("requested")
            rows.append(
                [s.cli, "factor spread used (of the requested, in log)", f"{used:g} of {asked:g}"]
            )
            if used != asked:
                rows[-1][2] += f": {spread.get('reason', '')}"
        rob = r.get("robustness")
        if s.name == "tune" and isinstance(rob, dict):
            rel = rob.get("relative_spread") or {}
            text = ", ".join(f"{k} {100 * v:.3g} %" for k, v in rel.items())
            rows.append(
                [s.cli, "robustness: plants drawn from", f"{rob.get('drawn_from', '?')} ({text})"]
            )
        if s.name == "tune" and isinstance(r.get("controllers"), dict):
            gains = {k: (v or {}).get("noise_gain") for k, v in r["controllers"].items()}
            rows.append(
                [
                    s.cli,
                    "noise gain (sensor noise to valve command, RMS ratio)",
                    ", ".join(
                        f"{k} {g:.4g}" if isinstance(g, int | float) else f"{k} n/a"
                        for k, g in gains.items()
                    ),
                ]
            )
    return rows


def verdict(sections: Sequence[StageSection]) -> Verdict:
    """Green only when every stage ran and every check of every stage passed (stages not in
    the manifest are ignored)."""
    present = [s for s in sections if s.ran or s.state != "not in manifest"]
    ran = [s for s in present if s.ran]
    n_checks = sum(len(_checks(s)) for s in ran)
    failed = warnings(ran)
    missing = [s.cli for s in present if not s.ran]
    stale = [s.cli for s in ran if s.state != "up-to-date"]
    if failed:
        by_stage = sorted({w.stage for w in failed}, key=[s.cli for s in ran].index)
        return Verdict(
            FAILED,
            f"{len(failed)} of {n_checks} checks failed (in {', '.join(by_stage)}; by cause: "
            f"{_counts(failed)})" + (f"; not run: {', '.join(missing)}" if missing else ""),
        )
    if missing or stale:
        what = [f"not run: {', '.join(missing)}"] if missing else []
        what += [f"stale: {', '.join(stale)}"] if stale else []
        return Verdict(INCOMPLETE, f"{n_checks} checks passed; " + "; ".join(what))
    return Verdict(PASSED, f"all {n_checks} checks of {len(ran)} stages passed")


def _mpa(x: Any) -> str:
    return f"{x / 1e6:.4g} MPa" if isinstance(x, int | float) else "—"


def chain(sections: Sequence[StageSection]) -> list[list[str]]:
    """The operating point's path through the study: ``[stage, supply pressure, relief
    setting, from, how]`` per stage that records one (the sweep's: its optimum and verdict)."""
    rows = []
    for s in sections:
        r = s.results or {}
        if not s.ran or "operating_pressure" not in r:
            continue
        if "operating_pressure_rule" in r:  # the stage that chooses it
            v = (r.get("optimum_verdict") or {}).get("verdict", "?")
            how = (
                f"passed on {r['operating_pressure_rule']}; the fitted-minimum criterion ("
                f"minimum of the summed error): {_mpa(r.get('optimal_pressure'))} ({v})"
            )
            source = "chosen here"
        else:
            how = str(r.get("operating_pressure_detail", ""))
            source = str(r.get("operating_pressure_source", "?"))
        rows.append(
            [s.cli, _mpa(r["operating_pressure"]), _mpa(r.get("relief_setting")), source, how]
        )
    return rows


def stage_warnings(sections: Sequence[StageSection]) -> list[list[str]]:
    """Every non-fatal problem a stage that ran recorded (its ``results["warnings"]``: the
    :class:`~hydrocli.errors.HydroWarning` s it emitted), in pipeline order.
    """
    return [
        [s.cli, str(w)]
        for s in sections
        if s.ran
        for w in ((s.results or {}).get("warnings") or [])
    ]
