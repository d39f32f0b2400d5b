"""Figures of the ``tune`` stage: step responses, BP-PID gains, effort, robustness."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from hydrocli.stages.plotting import active_end

__all__ = ["figures"]


def figures(art: Any) -> dict[str, Figure]:
    """Step responses compared, BP-PID gains, control effort, robustness, scenarios.

    Parameters
    ----------
    art : hydrocli.artefacts.Artefact
        The tune stage's artefact.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        Figure name -> figure (sensor voltage in V, time in s).
    """
    r = art.results
    names = r["controller_order"]
    scen = r["scenario_order"]
    figs = {
        "step_responses": _fig_steps(art, scen[0], names, trim=True),
        "step_responses_full": _fig_steps(art, scen[0], names, trim=False),
    }
    bp = [n for n in names if r["controllers"][n]["type"] == "bppid"]
    if bp:
        figs["bppid_gains"] = _fig_gains(
            art, [s for s in scen if s in ("unit_step", "plant_change")] or scen[:1], bp[0]
        )
    if "bppid_credit" in r:
        figs["bppid_credit"] = _fig_credit(art)
    figs["control_effort"] = _fig_effort(art, scen, names)
    if "robustness" in r:
        figs["robustness"] = _fig_robustness(art, names)
    if len(scen) > 1:
        figs["scenarios"] = _fig_scenarios(art, scen, names)
    return figs


def _fig_robustness(art: Any, names: list[str]) -> Figure:

    rob = art.results["robustness"]
    panels = [("settling_time", "settling time (2 %) [s]"), ("overshoot", "overshoot [%]")]
    fixed = [n for n in names if n in rob.get("margins", {})]
    if fixed:
        panels += [("gain_margin", "gain margin [dB]"), ("phase_margin", "phase margin [deg]")]
    fig = Figure(figsize=(4.2 * len(panels), 4), layout="constrained")
    axes = fig.subplots(1, len(panels))
    for ax, (metric, label) in zip(axes, panels, strict=True):
        who = fixed if metric.endswith("margin") else names
        data = [art[f"robustness/{n}/{metric}"] for n in who]
        data = [d[np.isfinite(d)] for d in data]
        ax.boxplot(data, tick_labels=who, whis=(5, 95), showfliers=True)
        if metric.endswith("margin"):
            _truth_marks(ax, rob.get("linearisation_margins") or [], who, metric)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    if "relative_spread" in rob:
        how = ", ".join(f"{k} {100 * v:.2g} %" for k, v in rob["relative_spread"].items())
        how = f"{rob['drawn_from']}: {how}"
    elif rob.get("spreads"):
        sym = "sd " if rob["distribution"] == "normal" else "+/-"
        how = ", ".join(f"{k} {sym}{100 * v:g} %" for k, v in rob["spreads"].items())
    else:
        how = (
            f"{', '.join(rob['parameters'])} from the identified covariance "
            f"(x {rob['covariance_scale']:g})"
        )
    fig.suptitle(
        f"{rob['draws']} plants around the {rob['centre']} model ({how}); whiskers 5-95 %",
        fontsize=8,
    )
    return fig


def _truth_marks(ax: Any, truth: list[dict], who: list[str], metric: str) -> None:
    """The simulator's linearisation's margins (the truth of a simulated run) on the boxes."""
    key = "gain_margin_db" if metric == "gain_margin" else "phase_margin_deg"
    forces = sorted({t["force"] for t in truth})
    for t in truth:
        if t["controller"] not in who or t[key] is None:
            continue
        k = forces.index(t["force"])
        label = f"linearisation at {t['force'] / 1e3:.3g} kN"
        first = t["controller"] == next(x["controller"] for x in truth if x["force"] == t["force"])
        ax.plot([who.index(t["controller"]) + 1], [t[key]], "D", color=f"C{3 + k}", ms=6,
                label=label if first else None)  # fmt: skip
    if truth:
        ax.legend(fontsize=7)


def _fig_steps(art: Any, sc: str, names: list[str], trim: bool) -> Figure:
    """Step responses; ``trim``: only until every signal has stopped changing."""

    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.add_subplot()
    t = art[f"{sc}/t"]
    if trim:
        ys = [art[f"{sc}/{names[0]}/r"], *(art[f"{sc}/{n}/y"] for n in names)]
        ax.set_xlim(float(t[0]), active_end(t, ys))
    ax.plot(t, art[f"{sc}/{names[0]}/r"], "k--", lw=0.8, label="reference")
    for n in names:
        ts = art.results["metrics"][sc][n]["step"]["settling_time_2"]
        lab = f"{n} (t_s,2% = {ts:.3f} s)" if np.isfinite(ts) else f"{n} (not settled)"
        ax.plot(t, art[f"{sc}/{n}/y"], label=lab)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("force-sensor output [V]")
    ax.set_title(
        f"{sc}: step responses" + ("" if trim else " (whole record)"),
        fontsize=10,
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def _fig_gains(art: Any, scen: list[str], name: str) -> Figure:

    fig = Figure(figsize=(8, 2.6 * len(scen) + 0.5), layout="constrained")
    axes = fig.subplots(len(scen), 1, squeeze=False)[:, 0]
    for ax, sc in zip(axes, scen, strict=True):
        g = art[f"{sc}/{name}/gains"]
        t = art[f"{sc}/t"]
        for j, lab in enumerate(("Kp", "Ki", "Kd")):
            ax.plot(t, g[:, j], label=f"{lab} (final {g[-1, j]:.3g})")
        ax.set_title(f"BP-PID gains, {sc}", fontsize=10)
        ax.set_ylabel("per-sample gain")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    return fig


def _fig_effort(art: Any, scen: list[str], names: list[str]) -> Figure:

    fig = Figure(figsize=(10, 4), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    t = art[f"{scen[0]}/t"]
    for n in names:
        ax1.plot(t, art[f"{scen[0]}/{n}/u"], label=n)
    ax1.set_xlabel("time [s]")
    ax1.set_ylabel("controller output u [V]")
    ax1.set_title(f"control signal, {scen[0]}", fontsize=10)
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    w = 0.8 / len(names)
    x = np.arange(len(scen))
    for i, n in enumerate(names):
        vals = [art.results["metrics"][s][n]["step"]["control_effort"] for s in scen]
        ax2.bar(x + i * w, vals, w, label=n)
    ax2.set_xticks(x + w * (len(names) - 1) / 2, scen, rotation=30, fontsize=8)
    ax2.set_ylabel("integral |u| dt [V s]")
    ax2.set_title("control effort per scenario (first step)", fontsize=10)
    ax2.legend(fontsize=8)
    return fig


def _fig_scenarios(art: Any, scen: list[str], names: list[str]) -> Figure:

    cols = min(3, len(scen))
    rows = math.ceil(len(scen) / cols)
    fig = Figure(figsize=(4 * cols, 3 * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    for ax, sc in zip(axes, scen, strict=False):
        t = art[f"{sc}/t"]
        ax.plot(t, art[f"{sc}/{names[0]}/r"], "k--", lw=0.8)
        for n in names:
            ax.plot(t, art[f"{sc}/{n}/y"], label=n, lw=1)
        ax.set_title(sc, fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes[len(scen) :]:
        ax.set_visible(False)
    axes[0].legend(fontsize=7)
    fig.supxlabel("time [s]")
    fig.supylabel("output [V]")
    return fig


_LABELS = {
    "learning": "BP-PID (learning)",
    "frozen": "same network, frozen",
    "initial_gains": "fixed PID at its initial gains",
}


def _fig_credit(art: Any) -> Figure:
    """Seed 0's responses (manifest PID and the three BP-PID variants); per-seed spread."""

    c = art.results["bppid_credit"]
    sc = c["scenario"]
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    ax1, ax2, ax3 = fig.subplots(1, 3, width_ratios=(2.2, 1, 1))
    t = art[f"{sc}/t"]
    if "pid" in art.results["controller_order"]:
        ax1.plot(t, art[f"{sc}/pid/y"], color="0.5", lw=1, label="manifest PID")
    for v, lab in _LABELS.items():
        ax1.plot(t, art[f"credit/seed0/{v}/y"], lw=1, label=lab)
    ax1.set_xlim(0, min(t[-1], 4 * max(1e-3, _finite_max(art, "credit/initial_gains"))))
    ax1.set_xlabel("time [s]")
    ax1.set_ylabel("output [V]")
    ax1.set_title(f"{sc}, the tuned network (seed 0)", fontsize=10)
    ax1.legend(fontsize=7)
    ax1.grid(alpha=0.3)
    for ax, metric, label in (
        (ax2, "overshoot", "overshoot [%]"),
        (ax3, "iae", "IAE [V s]"),
    ):
        data = [art[f"credit/{v}/{metric}"] for v in _LABELS]
        ax.boxplot([d[np.isfinite(d)] for d in data], tick_labels=["learn", "frozen", "fixed"])
        for i, d in enumerate(data):
            ax.plot(np.full(d.size, i + 1.0), d, ".", color="k", alpha=0.4, ms=3)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.set_title(f"{c['seeds']} seeded networks", fontsize=9)
    return fig


def _finite_max(art: Any, prefix: str) -> float:

    x = art[f"{prefix}/settling_time_2"]
    x = x[np.isfinite(x)]
    return float(x.max()) if x.size else 0.25
