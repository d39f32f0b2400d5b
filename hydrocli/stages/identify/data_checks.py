"""Identify's checks of the record itself (docs/identification.md, "Recordings judged by their
data"):

* ``residual_whiteness`` -- the validation residuals' autocorrelation leaves its 99 % bound at
  no more than ``checks.max_lags_outside`` of the lags (at least one): white residuals are what
  the standard errors assume; coloured ones mean missed dynamics or nonlinearity;
* ``input_residual_independence`` -- the same for their cross-correlation with the input at
  lags where the input leads (``k >= 0``);
* ``model_matches_data_at_crossover`` -- inside the validated band, the model's magnitude at
  the loop crossover is within ``checks.max_crossover_error_db`` of the data's own estimate;
* ``closed_loop_gain_bias`` -- a record taken in closed loop (declared, a command column, or
  detected by :func:`feedback_test`) identified directly ``u -> y`` gives a biased static gain.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hydrocli.outputs import check

__all__ = [
    "FEEDBACK_LAGS",
    "FEEDBACK_Z",
    "lags_allowed",
    "feedback_test",
    "experiment_of",
    "crossover_agreement",
    "data_checks",
]

#: Past samples of each signal in :func:`feedback_test`, and the |z| above which a record is
#: taken as closed loop (two-sided p < 0.3 %).
FEEDBACK_LAGS = 30
FEEDBACK_Z = 3.0

#: What a closed-loop record's bias asks for, in words (the check's message).
REMEDY = (
    "take an open-loop record (datagen configuration: open_loop, the valve excited around its "
    "null), or use a closed-loop method that handles the feedback: the indirect approach "
    "(identify command -> force and divide out the known controller), the joint input-output "
    "approach, or instrumental variables with the command as instrument"
)


def experiment_of(dg: Any) -> dict:
    """How the record was made (``configuration``: closed or open loop, None if nobody says)."""
    r = getattr(dg, "results", {}) or {}
    source = r.get("source", "unknown")
    configuration = r.get("configuration") or (
        "closed_loop" if "command" in getattr(dg, "data", {}) else None
    )
    origin = r.get("configuration_source") or ("datagen" if configuration else None)
    return {
        "source": source,
        "configuration": configuration,
        "configuration_source": origin,
        "approach": "direct: u -> y (the controller output, or the excitation, is the input)",
    }


def lags_allowed(lags: int, fraction: float) -> int:
    """Lags allowed outside a 99 % bound: ``fraction`` of them, at least one."""
    return max(1, int(np.floor(fraction * lags)))


def feedback_test(u: np.ndarray, y: np.ndarray, lags: int = FEEDBACK_LAGS) -> tuple[float, float]:
    """Evidence of feedback in a record: the partial correlation of ``u(t)`` and ``y(t)``, and
    its z statistic (about N(0, 1) without feedback).

    Both are regressed on ``lags`` past samples of each (and a constant); the correlation of
    the two residuals -- their innovations -- is Fisher-transformed.  In open loop ``u(t)`` is
    the experimenter's, independent of the output's innovation at that instant (the plant is
    strictly proper); under feedback the controller computes ``u(t)`` from the measured
    ``y(t)`` (negative feedback: ``z < 0``).
    """
    u, y = np.asarray(u, float) - np.mean(u), np.asarray(y, float) - np.mean(y)
    rows = np.arange(lags, u.size)
    X = np.column_stack(
        [u[rows - k] for k in range(1, lags + 1)]
        + [y[rows - k] for k in range(1, lags + 1)]
        + [np.ones(rows.size)]
    )
    coef, *_ = np.linalg.lstsq(X, np.column_stack([u[rows], y[rows]]), rcond=None)
    e = np.column_stack([u[rows], y[rows]]) - X @ coef
    den = float(np.sqrt((e[:, 0] @ e[:, 0]) * (e[:, 1] @ e[:, 1])))
    r = float(e[:, 0] @ e[:, 1] / den) if den > 0 else 0.0
    z = float(np.arctanh(np.clip(r, -0.999999, 0.999999)) * np.sqrt(rows.size - X.shape[1] - 1))
    return r, z


def crossover_agreement(audit: dict, ds: dict, limit_db: float) -> dict | None:
    """``model_matches_data_at_crossover``: the model's |G| against the data's own (Welch)
    estimate at the loop crossover; None when the crossover is outside the validated band
    (``crossover_in_band`` then fails instead) or below the estimate's lowest frequency."""
    wc, band = audit["crossover"]["model"], audit["band"]
    if wc is None or not band["low"] <= wc <= band["high"]:
        return None
    w_m, m_db = ds["audit/omega"].data, ds["audit/model/magnitude"].data
    w_d, d_db = ds["audit/data/omega"].data, ds["audit/data/magnitude"].data
    if not w_d[0] <= wc <= w_d[-1]:  # below the estimate's resolution: nothing to compare
        return None
    lw = np.log(wc)
    gap = float(np.interp(lw, np.log(w_m), m_db) - np.interp(lw, np.log(w_d), d_db))
    return check(
        "model_matches_data_at_crossover",
        abs(gap),
        limit_db,
        "dB",
        "<=",
        f"at the loop crossover {wc:.4g} rad/s the model's |G| is {gap:+.3g} dB from the data's "
        f"own estimate (allowed {limit_db:g} dB)",
    )


def data_checks(
    params: Any, experiment: dict, resid: dict, ds: dict, u: np.ndarray, y: np.ndarray
) -> list[dict]:
    """The record's three checks (CHECKS_CONVENTION); ``experiment`` gets the feedback test and,
    if the record did not say, the configuration the test found."""
    v = resid["validation"]
    lags = params.residual_lags
    allowed = lags_allowed(lags, params.checks.max_lags_outside)
    xlags = ds["residuals/validation/xlags"].data
    xcorr = ds["residuals/validation/xcorr"].data
    ahead = int(np.sum(np.abs(xcorr[xlags >= 0]) > v["xcorr_bound"]))
    r, z = feedback_test(u, y)
    experiment["feedback_test"] = {"partial_correlation": r, "z": z, "threshold": FEEDBACK_Z}
    if experiment.get("configuration") is None:
        found = abs(z) > FEEDBACK_Z
        experiment["configuration"] = "closed_loop" if found else "open_loop"
        experiment["configuration_source"] = (
            f"detected: the input answers the output within the sample (z = {z:.3g})"
            if found
            else f"not declared; no feedback found (z = {z:.3g}, |z| <= {FEEDBACK_Z:g})"
        )
    return [
        check(
            "residual_whiteness",
            v["autocorr_outside"],
            allowed,
            "lags",
            "<=",
            f"validation residuals' autocorrelation outside its 99 % bound at "
            f"{v['autocorr_outside']} of {lags} lags (allowed {allowed})"
            + ("" if v["autocorr_outside"] <= allowed else ": missed dynamics or nonlinearity"),
        ),
        check(
            "input_residual_independence",
            ahead,
            allowed,
            "lags",
            "<=",
            f"residual-input cross-correlation outside its bound at {ahead} of {lags + 1} lags "
            f"where the input leads (allowed {allowed})",
        ),
        _bias_check(experiment),
    ]


def _bias_check(experiment: dict) -> dict:
    """``closed_loop_gain_bias``: a closed-loop record identified directly u -> y."""
    closed = experiment.get("configuration") == "closed_loop"
    where = experiment.get("configuration_source") or "declared"
    return check(
        "closed_loop_gain_bias",
        1.0 if closed else 0.0,
        0.0,
        "",
        "<=",
        (
            f"closed-loop record ({where}) identified directly u -> y: feedback correlates the "
            "input with the noise and the static gain comes out biased (3-16x low on simulated "
            "records of a 63/35 mm 6 MPa bench, 2.6x high on a recorded valve-lag and "
            f"Coulomb-friction plant: docs/identification.md); {REMEDY}"
        )
        if closed
        else f"open-loop record ({where}): the direct estimate is consistent",
    )
