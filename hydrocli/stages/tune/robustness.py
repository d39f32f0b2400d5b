"""The tune stage's robustness: every controller on plants drawn around the tuned model.

The draws cover what is known to be unknown (``robustness.draw: auto``, the default): the
manifest's stated spreads, the identified parameters' covariance, and the model error the
identification's audit measured (:func:`hydrocli.control.robustness.model_error_factors`),
combined as independent multipliers.  In a simulated run the simulator is the truth: its
linearisation at the operating points (0 N and the identification record's mean force) must
lie inside the drawn family's margin range (p5 to p95), or a check fails saying by how much.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hydrocli.control import robustness as rb
from hydrocli.control.design import margins_on_grid
from hydrocli.control.pid import PID, discretise_plant
from hydrocli.errors import InputError
from hydrocli.outputs import check
from hydrocli.plant.linear import from_physical, linearise
from hydrocli.plant.nonlinear import settled_supply_pressure
from hydrocli.stages.base import Dataset, StageContext
from hydrocli.stages.physics import plant_params
from hydrocli.stages.tune.params import Params
from hydrocli.stages.tune.results import CHECKS
from hydrocli.stages.tune.steps import step_volts

__all__ = ["robustness", "identified_covariance", "truth_margins", "family_checks", "CHECKS"]


def robustness(
    params: Params, ctx: StageContext, ctrls: dict[str, Any], source: str, ts: float, n: int
) -> tuple[dict[str, Dataset], dict[str, Any]]:
    """Every controller, from its initial state, on plants drawn around the tuned model: the
    draws' datasets and their summary.

    The draws scale parameters of the structured model (Eq. 12): the identify artefact's
    ``results["model"]``, or the bench's linearised physics with ``model: nominal``. Only the
    scenario's reference is used (not its noise or plant change).
    """
    s = params.robustness
    assert s is not None
    sc = next(x for x in params.scenarios if x.name == (s.scenario or params.scenarios[0].name))
    r = np.full(n, step_volts(sc, ctx))
    if sc.change_at is not None and sc.after is not None:
        r[int(round(sc.change_at / ts)) :] = sc.after
    art = ctx.inputs.get("identify") if source == "identified" else None
    centre = _centre(ctx, art)
    names, factors, sources, basis = _draws(s, art, ctx)
    with ctx.progress("robustness draws", s.draws) as task:
        factors, values = rb.monte_carlo(
            centre, ctrls, r, ts, s, ctx.rng("robustness"), ctx.executor, task,
            drawn=(names, factors),
        )  # fmt: skip
    ctrl_names = list(ctrls)
    ds = {
        "robustness/factors": Dataset(
            factors, "", f"parameter multipliers per draw: {', '.join(names)}"
        )
    }
    for j, name in enumerate(ctrl_names):
        for k, (metric, unit) in enumerate(rb.METRICS.items()):
            ds[f"robustness/{name}/{metric}"] = Dataset(
                values[:, j, k], unit, f"{metric} per draw ({sc.name}; NaN: undefined)"
            )
    summary = rb.summarise(ctrl_names, values)
    margins = _margin_table(summary)
    truth = truth_margins(ctx, ctrls, ts, art) if _simulated(art, source) else None
    checks = family_checks(margins, truth) if truth else []
    return ds, {
        "draws": s.draws,
        "drawn_from": basis,
        "parameters": names,
        "sources": sources,
        "relative_spread": {
            n: float(np.std(factors[:, j])) for j, n in enumerate(names)
        },  # the combined spread each parameter was drawn with (std of its multiplier)
        "distribution": s.distribution,
        "spreads": dict(s.spreads) if s.draw != "covariance" else None,
        "covariance_scale": s.covariance_scale if "covariance" in basis else None,
        "scenario": sc.name,
        "centre": source,
        "summary": summary,
        "margins": margins,
        "linearisation_margins": truth,
        "checks": checks,
        "verdict": rb.verdict(summary),
    }


def _centre(ctx: StageContext, art: Any) -> dict[str, float]:
    """The structured model the draws scale: identified (with its spool lag) or nominal."""
    if art is not None and "model" in art.results:
        centre = dict(art.results["model"])
        # the identified structure's spool lag: model/num, model/den carry it, the structured
        # parameters (Eq. 12) may not
        tau = art.results.get("valve_time_constant")
        if tau:
            centre["tau_v"] = float(tau)
        return centre
    return from_physical(plant_params(ctx.bench, ctx.inputs), valve_lag=True).as_dict()


def _simulated(art: Any, source: str) -> bool:
    """A simulated run: the nominal model, or an identification audited against the truth."""
    if source == "nominal":
        return True
    audit = (getattr(art, "results", None) or {}).get("audit") or {}
    return "linearisation" in (audit.get("crossover") or {})


def _margin_table(summary: dict[str, Any]) -> dict[str, Any]:
    """Per fixed-gain controller: gain and phase margin p5 / median / p95 over the draws."""
    out = {}
    for name, st in summary.items():
        gm, pm = st.get("gain_margin", {}), st.get("phase_margin", {})
        if gm.get("median") is None and pm.get("median") is None:
            continue
        out[name] = {
            "gain_margin_db": [gm.get("p05"), gm.get("median"), gm.get("p95")],
            "phase_margin_deg": [pm.get("p05"), pm.get("median"), pm.get("p95")],
        }
    return out


def truth_margins(
    ctx: StageContext, ctrls: dict[str, Any], ts: float, art: Any = None
) -> list[dict[str, Any]]:
    """Each fixed-gain controller's margins on the simulator's linearisation, at 0 N and, when
    the identify audit names one, at the identification record's operating point (its load
    pressure), both at the supply pressure the stage runs at.

    Margins without a crossing are ``None``; an unstable loop has ``None`` margins and
    ``stable`` False.
    """
    plant = plant_params(ctx.bench, ctx.inputs)
    op = ((getattr(art, "results", None) or {}).get("audit") or {}).get("operating_point") or {}
    p_s = float(op.get("supply_pressure") or settled_supply_pressure(plant))
    points = [0.0] + ([float(op["load_pressure"])] if op.get("load_pressure") else [])
    out = []
    for p_L in points:
        sampled = discretise_plant(linearise(plant, p_s, p_L), ts)
        for name, c in ctrls.items():
            if type(c) is not PID:
                continue
            gm, pm = margins_on_grid(sampled, c)
            out.append(
                {
                    "controller": name,
                    "force": p_L * plant.A_p,
                    "load_pressure": p_L,
                    "supply_pressure": p_s,
                    "stable": not (math.isnan(gm) or math.isnan(pm)),
                    "gain_margin_db": float(gm) if np.isfinite(gm) else None,
                    "phase_margin_deg": float(pm) if np.isfinite(pm) else None,
                }
            )
    return out


def _excess(value: float | None, lo: float | None, hi: float | None) -> float:
    """How far ``value`` lies outside ``[lo, hi]`` (0 inside; inf when either is undefined)."""
    if value is None or lo is None or hi is None:
        return math.inf
    return max(lo - value, value - hi, 0.0)


def family_checks(margins: dict[str, Any], truth: list[dict[str, Any]]) -> list[dict]:
    """The linearisation's margins lie inside the drawn family's p5-p95 range: one check per
    margin (:data:`CHECKS`), valued at the largest excess over the controllers and operating
    points [dB, deg]."""
    out = []
    for name, key, unit in (
        (CHECKS[0], "gain_margin_db", "dB"),
        (CHECKS[1], "phase_margin_deg", "deg"),
    ):
        worst, parts = 0.0, []
        for t in truth:
            lo, _, hi = (margins.get(t["controller"]) or {}).get(key, [None, None, None])
            e = _excess(t[key], lo, hi)
            worst = max(worst, e)
            shown = "none" if t[key] is None else f"{t[key]:.3g} {unit}"
            rng = "undefined" if lo is None or hi is None else f"{lo:.3g}-{hi:.3g} {unit}"
            parts.append(
                f"{t['controller']} at {t['force'] / 1e3:.3g} kN: {shown} vs drawn p5-p95 "
                f"{rng}" + ("" if e == 0 else f" (outside by {e:.3g} {unit})")
            )
        out.append(
            check(
                name,
                worst,
                0.0,
                unit,
                "<=",
                "the simulator's linearisation "
                + ("lies inside" if worst == 0 else "lies OUTSIDE")
                + " the drawn family's margins: "
                + "; ".join(parts),
            )
        )
    return out


def identified_covariance(art: Any) -> tuple[list[str], np.ndarray, np.ndarray] | None:
    """The identified parameters ``(names, values, cov)`` of an identify artefact, or None
    without a finite covariance of positive estimates.

    Reads ``results["estimators"][results["model_source"]]``: ``covariance`` if stored, else
    ``std_error`` and ``correlation`` (cov = s_i s_j rho_ij).
    """
    if art is None:
        return None
    r = art.results
    est = (r.get("estimators") or {}).get(r.get("model_source") or "")
    if not est or "parameters" not in est:
        return None
    names = list(est["parameters"])
    values = np.array([est["parameters"][k] for k in names], dtype=float)
    if "covariance" in est:
        cov = np.asarray(est["covariance"], dtype=float)
    elif "std_error" in est and "correlation" in est:
        se = np.array([est["std_error"][k] for k in names], dtype=float)
        cov = np.outer(se, se) * np.asarray(est["correlation"], dtype=float)
    else:
        return None
    ok = cov.shape == (values.size, values.size) and np.all(np.isfinite(cov))
    return (names, values, cov) if ok and np.all(values > 0) else None


def _draws(s: Any, art: Any, ctx: StageContext) -> tuple[list[str], np.ndarray, dict, str]:
    """Multipliers per draw, their parameters, each spread's source, and the basis in words."""
    rng = ctx.rng("robustness")
    parts: list[tuple[list[str], np.ndarray]] = []
    sources: dict[str, list[str]] = {}
    basis: list[str] = []

    def add(names: list[str], f: np.ndarray, why: dict[str, str], what: str) -> None:
        parts.append((names, f))
        basis.append(what)
        for n in names:
            sources.setdefault(n, []).append(f"{what}: {why[n]}")

    if s.draw in ("auto", "spreads"):
        add(
            list(s.spreads),
            rb.draw_factors(s, rng),
            {n: f"{v:.3g} relative ({s.distribution})" for n, v in s.spreads.items()},
            "manifest spreads",
        )
    found = identified_covariance(art) if s.draw in ("auto", "covariance") else None
    if s.draw == "covariance" and found is None:
        raise InputError(
            "tune: robustness.draw is 'covariance' but the identify artefact holds no "
            "finite covariance of the model's parameters (use draw: spreads)"
        )
    if found is not None:
        names, values, cov = found
        try:
            f = rb.draw_covariance(values, cov, s.draws, rng, s.covariance_scale)
        except ValueError as exc:
            raise InputError(f"tune: robustness: {exc}") from None
        se = np.sqrt(np.diag(cov)) / values * s.covariance_scale
        add(names, f, {n: f"{e:.3g} relative" for n, e in zip(names, se, strict=True)},
            "covariance of the identified parameters")  # fmt: skip
    audit = (getattr(art, "results", None) or {}).get("audit") if s.draw == "auto" else None
    if audit:
        names, f, why = rb.model_error_factors(audit, s.draws, rng, s.unvalidated_spread)
        if names:
            add(names, f, why, "model error the identify audit measured")
    names, factors = rb.union(s.draws, parts)
    return names, factors, sources, " + ".join(basis)
