"""The ``orthogonal`` stage's ``results`` keys: one spelling each, with its SI unit and meaning."""

from __future__ import annotations

from hydrocli.stages.base import ResultKey as _K

__all__ = ["RESULT_KEYS"]

RESULT_KEYS: dict[str, _K] = {
    "array": _K("", "orthogonal array used, e.g. L16(4^5)"),
    "runs": _K("", "number of runs"),
    "mode": _K("", "simulated, or table (--from-table)"),
    "factors": _K("", "per factor: column, levels (SI), unit, given_as, nominal"),
    "unassigned_columns": _K("", "array columns without a factor"),
    "flags": _K("", "run numbers that were unstable, not settled, saturated, ..."),
    "rank_by": _K("", "response whose range R ranks the factors"),
    "goal": _K("", "min or max: which level mean is best"),
    "ranking": _K("", "factors by R, largest first"),
    "selected": _K("", "factors handed to identification"),
    "not_selected_confounded": _K("", "gain-only factors skipped (if any)"),
    "responses": _K("", "per response: K, k, R, ranking, best_level, unit, anova"),
    "warnings": _K("", "what weakens the analysis (missing values, unbalanced design)"),
    "orthogonal": _K("", "whether the table's design is balanced (table mode)"),
    "checks": _K("", "every check of the stage: name, value, limit, unit, kind, passed"),
    "checks_failed": _K("", "names of the failed checks"),
    "conclusion": _K("", "'ranked', or 'no conclusion' (R ~ 0 or ranking not robust)"),
    "conclusion_reason": _K("", "why there is no conclusion (if none)"),
    "selection_source": _K("", "range (the test's ranking) or fallback"),
    "fallback_rule": _K("", "what the fallback selection is (if selection_source fallback)"),
    "selected_by_range": _K("", "the range selection that was not trusted (if fallback)"),
    "spread": _K("", "requested and used spread of the scale factors, and why (simulated)"),
    "nominal_check": _K("", "nominal linear model vs nonlinear plant, small step (simulated)"),
    "robustness": _K("", "selection under other factor-to-column assignments"),
    "sensitivity": _K("", "d response / d ln p at nominal, beside R (simulated)"),
    "controller": _K(
        "",
        "the study's PID: source (manifest or designed from the bench), gains, output limit "
        "[V] and its rule, margins on the bench's linearisation, how it was designed",
    ),
}
