"""The pressure sweep's figures: error surface, summed-error fits, step responses."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from hydrocli.stages.plotting import active_end

__all__ = ["figures"]


def figures(artefact: Any) -> dict[str, Figure]:
    """Error surface, summed-error fit, step responses at three pressures (MPa, N, s)."""
    out = {
        "error_surface": _surface(artefact),
        "error_fit": _fit(artefact),
        "step_responses": _steps(artefact),
    }
    if "recommendations" in artefact.results and "hydraulic_power" in artefact:
        out["pressure_tradeoff"] = _tradeoff(artefact)
    return out


def _tradeoff(art: Any) -> Figure:
    """Summed error against pressure and against hydraulic power, every rule's answer marked."""

    r = art.results
    P = np.asarray(art["pressures"], dtype=float) / 1e6
    y = np.asarray(art["summed_error"], dtype=float)
    kw = np.asarray(art["hydraulic_power"], dtype=float) / 1e3
    recs = r["recommendations"]
    unit = r["error_units"][r["criterion"]]
    fig = Figure(figsize=(10, 4.2), layout="constrained")
    a1, a2 = fig.subplots(1, 2)
    a1.plot(P, y, "ko-", label=f"summed {r['criterion']}")
    wb = recs.get("within_best")
    if wb:
        a1.axhspan(wb["best_error"], wb["best_error"] * (1 + wb["parameter"]), color="C2",
                   alpha=0.15, label=f"within {wb['parameter']:.0%} of the best")  # fmt: skip
    a2.plot(kw, y, "ko-")
    marks = [(k, v["pressure"]) for k, v in recs.items() if "pressure" in v]
    for i, (rule, p) in enumerate(marks):
        chosen = rule == r.get("recommend")
        e = float(np.interp(p / 1e6, P, y))
        w = float(np.interp(p / 1e6, P, kw))
        style = {"color": f"C{i + 1}", "lw": 2.0 if chosen else 1.0, "ls": "-" if chosen else "--"}
        passed = chosen and abs(p - r["recommended_pressure"]) <= 1e-9 * p
        tag = f"{rule}: {p / 1e6:.3f} MPa" + (" (passed on)" if passed else "")
        a1.axvline(p / 1e6, label=tag, **style)
        a2.plot([w], [e], "o", ms=9 if chosen else 6, color=style["color"], label=tag)
    rec = float(r.get("recommended_pressure", np.nan))
    pick = float(r.get("rule_pressure", rec))
    if np.isfinite(rec) and abs(rec - pick) > 1e-9 * rec:
        tag = f"passed on: {rec / 1e6:.3f} MPa (raised to the 2/3 rule)"
        a1.axvline(rec / 1e6, color="k", lw=2.0, label=tag)
        a2.plot([np.interp(rec / 1e6, P, kw)], [np.interp(rec / 1e6, P, y)], "ks", ms=8, label=tag)
    a1.set_xlabel("supply pressure [MPa]")
    a1.set_ylabel(f"summed {r['criterion']} [{unit}]")
    a1.set_title("Error against pressure: where the returns diminish")
    a2.set_xlabel("hydraulic power p_s Q [kW] (throttled to heat while holding)")
    a2.set_title("Error against hydraulic power")
    for ax in (a1, a2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return fig


def _surface(art: Any) -> Figure:
    """Heat map of the error over pressure x force; the colour scale is set by the cells the
    supply can reach (an unreachable cell's error is the missing force, not tracking)."""

    crit = art.results["criterion"]
    P, F = art["pressures"] / 1e6, art["forces"] / 1e3
    E = np.asarray(art[f"error/{crit}"], dtype=float)
    bad = art["unreachable"].astype(bool)
    shown = np.where(bad, np.nan, E)
    fig = Figure(figsize=(7, 4.8), layout="constrained")
    ax = fig.add_subplot()
    mesh = ax.pcolormesh(_edges(P), _edges(F), shown.T, cmap="viridis", shading="flat")
    unit = art.units.get(f"error/{crit}", "")
    fig.colorbar(mesh, ax=ax, label=f"{crit} [{unit}] (reachable cells)")
    if bad.any():
        i, j = np.nonzero(bad)
        ax.scatter(P[i], F[j], marker="x", color="#c0392b", s=40, label="unreachable (F > A_p p_s)")
    rho = np.asarray(art["loop_radius"], dtype=float) if "loop_radius" in art.data else None
    if rho is not None and (rho >= 1.0).any():
        i, j = np.nonzero(rho >= 1.0)
        ax.scatter(
            P[i], F[j], marker="o", facecolors="none", edgecolors="#e67e22", s=80,
            label="unstable loop (|z| >= 1): left out",
        )  # fmt: skip
    if bad.any() or (rho is not None and (rho >= 1.0).any()):
        ax.legend(loc="upper right", fontsize=8)
    ax.set_xlabel("relief pressure [MPa]")
    ax.set_ylabel("force command [kN]")
    ax.set_title("Force error over pressure and command")
    return fig


def _edges(x: np.ndarray) -> np.ndarray:
    """Cell edges around centres ``x`` (midpoints; a single value gets a unit-wide cell)."""

    if x.size == 1:
        return np.array([x[0] - 0.5, x[0] + 0.5])
    mid = (x[1:] + x[:-1]) / 2
    return np.concatenate([[2 * x[0] - mid[0]], mid, [2 * x[-1] - mid[-1]]])


def _fit(art: Any) -> Figure:

    r = art.results
    fig = Figure(figsize=(7, 4.5))
    ax = fig.add_subplot()
    P = art["pressures"] / 1e6
    ax.plot(P, art["summed_error"], "ko", label="simulated (sum over forces)")
    grid = art["fit/pressure"] / 1e6
    for d, fit in sorted(r["fits"].items(), key=lambda kv: int(kv[0])):
        style = "-" if int(d) == r["degree"] else "--"
        ax.plot(
            grid,
            art[f"fit/degree_{d}"],
            style,
            label=f"degree {d}: min {fit['pressure'] / 1e6:.3f} MPa"
            + (
                f" ({fit['minimum']})" if "minimum" in fit else "" if fit["interior"] else " (edge)"
            ),
        )
    ax.axvline(r["optimal_pressure"] / 1e6, color="C3", lw=1, label="fitted optimum")
    if "operating_pressure" in r:
        ax.axvline(
            r["operating_pressure"] / 1e6,
            color="k",
            lw=1.5,
            ls=":",
            label=f"passed on: {r['operating_pressure'] / 1e6:.3f} MPa",
        )
    ax.set_xlabel("relief pressure [MPa]")
    ax.set_ylabel(f"summed {r['criterion']} [{r['error_units'][r['criterion']]}]")
    ax.set_title("Summed error and polynomial fits")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def _steps(art: Any) -> Figure:

    P = art["pressures"]
    t = art["response/t"]
    resp = art["response/force"]
    forces = art["forces"]
    p_opt = art.results["optimal_pressure"]
    picks = sorted({0, int(np.argmin(np.abs(P - p_opt))), P.size - 1})
    fig = Figure(figsize=(9, 3.6))
    axes = fig.subplots(1, len(picks), sharey=True, squeeze=False)[0]
    for ax, i in zip(axes, picks, strict=True):
        for j, f in enumerate(forces):
            ax.plot(t, resp[i, j] / 1e3, lw=1, color=f"C{j % 10}")
            ax.axhline(f / 1e3, color=f"C{j % 10}", lw=0.5, ls=":")
        tags = [n for n, k in (("lowest", 0), ("highest", P.size - 1)) if k == i]
        if i == int(np.argmin(np.abs(P - p_opt))):
            tags.append("optimum")
        ax.set_title(f"{P[i] / 1e6:.3f} MPa ({', '.join(tags)})")
        ax.set_xlabel("t [s]")
        ax.set_xlim(float(t[0]), active_end(t, list(resp[i])))
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("force [kN]")
    fig.suptitle("Step responses at the lowest, optimal and highest pressure")
    fig.tight_layout()
    return fig
