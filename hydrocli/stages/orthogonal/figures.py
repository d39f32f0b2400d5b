"""Figures of the orthogonal test: main effects, R beside the local sensitivities, the
ranking's robustness under column assignments, the runs' step responses and the nominal-model
check against the nonlinear plant.  Each reads only the stage's artefact.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from hydrocli.doe.responses import UNSTABLE

__all__ = [
    "figures",
    "main_effects",
    "nominal_check",
    "robustness",
    "sensitivity_vs_range",
    "step_responses",
]


def figures(artefact: Any) -> dict[str, Any]:
    """Every figure the artefact has data for: ``main_effects`` always; for simulated runs also
    ``sensitivity``, ``robustness`` (more than one assignment), ``step_responses`` and
    ``nominal_check``.
    """
    res = artefact.results
    figs = {"main_effects": main_effects(artefact)}
    if "sensitivity" in res:
        figs["sensitivity"] = sensitivity_vs_range(artefact)
    if "same" in (res.get("robustness") or {}):
        figs["robustness"] = robustness(artefact)
    if "step/y" in artefact:
        figs["step_responses"] = step_responses(artefact)
    if "nominal_check/t" in artefact:
        figs["nominal_check"] = nominal_check(artefact)
    return figs


def main_effects(art: Any) -> Any:
    """Mean response per level of each factor (one panel per factor)."""
    res = art.results
    resp = res["rank_by"]
    names = [str(n) for n in art["design/factors"]]
    k = np.asarray(art[f"range/{resp}/k"], dtype=float)
    fig = Figure(figsize=(2.6 * len(names) + 1, 3.2), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(names), sharey=True))
    unit = res["responses"][resp]["unit"]
    for j, (ax, name) in enumerate(zip(axes, names, strict=True)):
        info = res["factors"][name]
        vals = info["levels"]
        kk = k[j, : len(vals)]
        ax.plot(range(1, len(vals) + 1), kk, "o-")
        if info.get("given_as") == "scale":  # label by multiplier: the values are long numbers
            ticks = [f"{v / info['nominal']:.3g}x" for v in vals]
        else:
            ticks = [f"{v:.3g}" for v in vals]
        ax.set_xticks(range(1, len(vals) + 1), ticks, fontsize=7)
        rr = res["responses"][resp]["R"][name]
        ax.set_title(f"{name}  R={rr:.3g}" if rr is not None else name, fontsize=9)
        xunit = "x nominal" if info.get("given_as") == "scale" else info.get("unit", "")
        ax.set_xlabel(f"level [{xunit}]" if xunit else "level", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(f"mean {resp}" + (f" [{unit}]" if unit else ""))
    fig.suptitle(f"Main effects on {resp}; ranking {' > '.join(res['ranking'])}", fontsize=10)
    return fig


def step_responses(art: Any) -> Any:
    """All runs' closed-loop step responses [V] overlaid; unstable runs dashed red, labelled."""
    t, y = np.asarray(art["step/t"]), np.asarray(art["step/y"], dtype=float)
    r = float(art["step/r"])
    flags = np.asarray(art["runs/flags"])
    settle = np.asarray(art["runs/settling_time"], dtype=float)
    # Show the transients: up to twice the slowest settling time of the runs that settle.
    t_end = min(float(t[-1]), 2.0 * np.nanmax(settle)) if np.isfinite(settle).any() else t[-1]
    k_end = int(np.searchsorted(t, t_end, side="right"))
    t, y = t[:k_end], y[:, :k_end]  # draw only what is shown
    lo, hi = -0.2 * abs(r), 1.8 * abs(r)
    fig = Figure(figsize=(7.5, 4.2), layout="constrained")
    ax = fig.subplots()
    for i, row in enumerate(y):
        if flags[i] & UNSTABLE:
            _unstable_run(ax, t, row, i + 1, lo, hi)
        else:
            ax.plot(t, row, lw=0.9, zorder=2, label=f"run {i + 1}")
    ax.axhline(r, color="k", lw=0.8, ls=":")
    ax.axhspan(0.98 * r, 1.02 * r, color="k", alpha=0.06, lw=0, label="2 % band")
    ax.set_xlim(0, t_end)
    ax.set_ylim(lo, hi)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("sensor output [V]")
    n_bad = int(np.count_nonzero(flags & UNSTABLE))
    ax.set_title(
        f"Closed-loop step responses of the {art.results['array']} runs"
        + (
            f" ({n_bad} unstable: dashed red, cut where they leave)"
            if n_bad
            else " (every run stable)"
        ),
        fontsize=10,
    )
    ax.legend(fontsize=6, ncol=2 if len(y) > 10 else 1, loc="lower right")
    ax.grid(alpha=0.3)
    return fig


def sensitivity_vs_range(art: Any) -> Any:
    """R of each factor beside the R its local sensitivity predicts, |S| ln(max/min level)."""
    res = art.results
    resp = res["rank_by"]
    names = [str(n) for n in art["design/factors"]]
    unit = res["responses"][resp]["unit"]
    R = [res["responses"][resp]["R"][n] or 0.0 for n in names]
    sens = res["sensitivity"]
    pred = [sens["predicted_R"][n] or 0.0 for n in names]
    x = np.arange(len(names))
    fig = Figure(figsize=(1.3 * len(names) + 3, 3.6), layout="constrained")
    ax = fig.subplots()
    ax.bar(x - 0.2, R, 0.4, label="R (range analysis)", color="tab:blue")
    ax.bar(
        x + 0.2, pred, 0.4, label="|dy/d ln p| x ln(max/min level) at nominal", color="tab:orange"
    )
    ax.set_xticks(x, names)
    ax.set_ylabel(f"{resp}" + (f" [{unit}]" if unit else ""))
    by_s = ", ".join(sens.get("selected") or sens["ranking"][:2])
    by_r = ", ".join(res.get("selected_by_range") or res["selected"])
    ax.set_title(
        f"Range R vs local sensitivity ({resp}): by R {by_r}; by sensitivity {by_s}",
        fontsize=9,
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    return fig


def robustness(art: Any) -> Any:
    """How often each factor is selected, and each selection made, over the assignments."""
    res = art.results
    rob = res["robustness"]
    names = [str(n) for n in art["design/factors"]]
    fig = Figure(figsize=(10, 3.8), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2, width_ratios=[1, 1.3])
    frac = [100 * rob["in_selection"][n] for n in names]
    first = [100 * rob["first"][n] for n in names]
    x = np.arange(len(names))
    ax1.bar(x - 0.2, frac, 0.4, label="selected", color="tab:blue")
    ax1.bar(x + 0.2, first, 0.4, label="ranked first", color="tab:gray")
    ax1.set_xticks(x, names, fontsize=8)
    ax1.set_ylim(0, 105)
    ax1.set_ylabel(f"% of {rob['assignments']} assignments")
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3, axis="y")
    ax1.set_title("Per factor", fontsize=9)
    sel = list(rob["selections"].items())[:8]
    labels = [k.replace("+", " + ") for k, _ in sel]
    counts = [100 * v / rob["assignments"] for _, v in sel]
    ax2.barh(np.arange(len(sel))[::-1], counts, color="tab:green")
    ax2.set_yticks(np.arange(len(sel))[::-1], labels, fontsize=8)
    ax2.axvline(
        100 * rob["threshold"],
        color="tab:red",
        ls="--",
        lw=1,
        label=f"threshold {100 * rob['threshold']:g} %",
    )
    ax2.set_xlim(0, 100)
    ax2.set_xlabel("% of assignments")
    ax2.legend(fontsize=8, loc="lower right")
    ax2.set_title("Selections made", fontsize=9)
    fig.suptitle(
        f"Ranking robustness over {rob['assignments']} factor-to-column assignments of "
        f"{rob['array']}: the design's selection in {100 * rob['same']:.0f} %",
        fontsize=10,
    )
    return fig


def nominal_check(art: Any) -> Any:
    """The nominal linear model's small closed-loop step [N] against the nonlinear plant's."""
    t = np.asarray(art["nominal_check/t"], dtype=float)
    nlin = np.asarray(art["nominal_check/nonlinear"], dtype=float)
    info = art.results["nominal_check"]
    F = float(info["force"])
    outside = np.nonzero(np.abs(nlin - F) > 0.02 * F)[0]
    settle = t[outside[-1]] if outside.size and outside[-1] + 1 < t.size else t[-1]
    t_end = min(float(t[-1]), max(3.0 * float(settle), 10 * float(t[1] - t[0])))
    fig = Figure(figsize=(7, 3.8), layout="constrained")
    ax = fig.subplots()
    ax.plot(t, nlin, color="k", lw=1.6, label="nonlinear plant")
    ax.plot(
        t,
        np.asarray(art["nominal_check/linear"]),
        color="tab:blue",
        lw=1.1,
        ls="--",
        label=f"nominal linear model (max diff {info['max_difference']:.2f} %)",
    )
    if info.get("valve_time_constant", 0) > 0:
        ax.plot(
            t,
            np.asarray(art["nominal_check/linear_without_lag"]),
            color="tab:orange",
            lw=0.9,
            ls=":",
            label=f"without the spool lag (max diff {info['max_difference_without_lag']:.2f} %)",
        )
    ax.axhline(F, color="0.5", lw=0.6)
    ax.set_xlim(0, t_end)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("force [N]")
    ov = info["overshoot"]
    ax.set_title(
        f"Nominal model check, {F:g} N closed-loop step: overshoot {ov['linear']:.1f} % "
        f"(linear) vs {ov['nonlinear']:.1f} % (nonlinear)",
        fontsize=9,
    )
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    return fig


def _unstable_run(ax: Any, t: np.ndarray, y: np.ndarray, run: int, lo: float, hi: float) -> None:
    """An unstable run up to where it leaves [lo, hi] (its divergent oscillation would ink
    over the whole plot), a cross there, and its run number: "unstable run #16"."""

    outside = np.flatnonzero(~np.isfinite(y) | (y < lo) | (y > hi))
    k = int(outside[0]) if outside.size else len(y)
    label = f"unstable run #{run}"
    if k < len(y):
        label += f" (leaves the plot at {t[k]:.3g} s)"
    ax.plot(t[:k], y[:k], color="tab:red", ls="--", lw=1.4, zorder=3, label=label)
    if k < len(y):
        x_mark, y_mark = t[k], float(np.clip(y[k] if np.isfinite(y[k]) else hi, lo, hi))
        ax.plot([x_mark], [y_mark], "x", color="tab:red", ms=9, mew=2, zorder=4)
        ax.annotate(
            f"unstable run #{run}",
            (x_mark, y_mark),
            xytext=(8, -12 if y_mark >= hi else 8),
            textcoords="offset points",
            color="tab:red",
            fontsize=8,
            fontweight="bold",
        )
