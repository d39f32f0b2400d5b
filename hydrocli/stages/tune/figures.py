"""Figures of the ``tune`` stage: step responses, BP-PID gains, effort, robustness, the loop.

The loop drawn: per controller the open loop L = C G_zoh of the sampled loop, as Bode and
Nyquist plots, on tune's model (solid) and on the bench's linearisation (dashed), gain and
phase margins marked, the identify stage's validated band shaded.  A BP-PID is drawn as the
fixed PID at the gains it hands the bench (its exported gains).
"""

from __future__ import annotations

import math
from typing import Any

import control
import numpy as np
from matplotlib.figure import Figure

from hydrocli.control.design import loop_margins, loop_tf
from hydrocli.control.pid import PID
from hydrocli.control.store import load_controllers
from hydrocli.stages.plotting import active_end, controller_colour

__all__ = ["figures", "loop_figures"]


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
    figs.update(loop_figures(art))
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
        box = ax.boxplot(data, tick_labels=who, whis=(5, 95), showfliers=True, patch_artist=True)
        for patch, n in zip(box["boxes"], who, strict=True):
            patch.set(facecolor=controller_colour(n), alpha=0.45)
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
        m = art.results["metrics"][sc][n]["step"]
        ts, band = m.get("settling_time", m["settling_time_2"]), m.get("settling_band", 0.02)
        lab = f"{n} (t_s = {ts:.3f} s, {100 * band:.3g} % band)" if np.isfinite(ts) else (
            f"{n} (not settled)")  # fmt: skip
        ax.plot(t, art[f"{sc}/{n}/y"], label=lab, color=controller_colour(n))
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
        for j, (lab, ls) in enumerate((("Kp", "-"), ("Ki", "--"), ("Kd", ":"))):
            ax.plot(t, g[:, j], ls=ls, color=controller_colour(name),
                    label=f"{lab} (final {g[-1, j]:.3g})")  # fmt: skip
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
        ax1.plot(t, art[f"{scen[0]}/{n}/u"], label=n, color=controller_colour(n))
    ax1.set_xlabel("time [s]")
    ax1.set_ylabel("controller output u [V]")
    ax1.set_title(f"control signal, {scen[0]}", fontsize=10)
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    w = 0.8 / len(names)
    x = np.arange(len(scen))
    for i, n in enumerate(names):
        vals = [art.results["metrics"][s][n]["step"]["control_effort"] for s in scen]
        ax2.bar(x + i * w, vals, w, label=n, color=controller_colour(n))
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
            ax.plot(t, art[f"{sc}/{n}/y"], label=n, lw=1, color=controller_colour(n))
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


#: The BP-PID's variants in its own colour (learning solid, frozen dashed); the fixed PID at
#: its initial gains in grey: no controller's colour is reused for another.
_VARIANT_STYLE: dict[str, dict[str, Any]] = {
    "learning": {"color": controller_colour("bppid")},
    "frozen": {"color": controller_colour("bppid"), "ls": "--"},
    "initial_gains": {"color": "0.45", "ls": "-."},
}


def _fig_credit(art: Any) -> Figure:
    """Seed 0's responses (manifest PID and the three BP-PID variants); per-seed spread."""

    c = art.results["bppid_credit"]
    sc = c["scenario"]
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    ax1, ax2, ax3 = fig.subplots(1, 3, width_ratios=(2.2, 1, 1))
    t = art[f"{sc}/t"]
    if "pid" in art.results["controller_order"]:
        ax1.plot(t, art[f"{sc}/pid/y"], color=controller_colour("pid"), lw=1, label="manifest PID")
    for v, lab in _LABELS.items():
        ax1.plot(t, art[f"credit/seed0/{v}/y"], lw=1, label=lab, **_VARIANT_STYLE[v])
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


# --------------------------------------------------------------------------- the loop
def loop_figures(art: Any) -> dict[str, Figure]:
    """``loop_bode`` and ``loop_nyquist`` per controller, margins marked, validated band shaded
    (none without ``results["loop"]``)."""
    loop = art.results.get("loop")
    if not loop:
        return {}
    plants = _loop_plants(art.results)
    loops = _loops(art, plants)
    return {
        "loop_bode": _fig_bode(loops, loop.get("validated_band")),
        "loop_nyquist": _fig_nyquist(loops),
    }


def _loop_plants(r: dict[str, Any]) -> dict[str, tuple[Any, str]]:
    """Tune's model and the linearisation at the first scenario's load, with their labels."""
    m = r["model"]
    out = {"model": (control.tf(m["num"], m["den"]), f"tune's {m['source']} model")}
    lins = r["loop"].get("linearisations") or []
    if lins:
        lin = lins[0]
        out["linearised"] = (
            control.tf(lin["num"], lin["den"]),
            f"linearisation at {lin['force'] / 1e3:.3g} kN ({lin['scenario']})",
        )
    return out


def _frozen(c: Any) -> PID:
    kp, ki, kd = c.gains
    return PID(kp, ki, kd, c.sample_time, c.output_limit, c.derivative_filter, c.delay)


def _loops(art: Any, plants: dict[str, tuple[Any, str]]) -> dict[str, dict[str, Any]]:
    """Controller -> plant -> frequency response of L and its margins."""
    out: dict[str, dict[str, Any]] = {}
    for name, c in load_controllers(art).items():
        pid = _frozen(c)
        w = np.logspace(-1, math.log10(math.pi / pid.sample_time), 600)
        out[name] = {"learning": not isinstance(c, PID)}
        for key, (tf, label) in plants.items():
            L = loop_tf(tf, pid)
            resp = np.asarray(L(np.exp(1j * w * pid.sample_time))).ravel()
            out[name][key] = {"w": w, "L": resp, "margins": loop_margins(tf, pid), "label": label}
    return out


def _fig_bode(loops: dict[str, dict[str, Any]], band: list[float] | None) -> Figure:

    names = list(loops)
    fig = Figure(figsize=(4.4 * len(names), 6.2), layout="constrained")
    axes = fig.subplots(2, len(names), squeeze=False, sharex=True)
    for j, name in enumerate(names):
        mag, ph = axes[0, j], axes[1, j]
        colour = controller_colour(name)
        for key, ls in (("model", "-"), ("linearised", "--")):
            if key not in loops[name]:
                continue
            d = loops[name][key]
            w, L = d["w"], d["L"]
            mag.semilogx(w, 20 * np.log10(np.abs(L)), ls=ls, color=colour, label=d["label"])
            ph.semilogx(w, np.degrees(np.unwrap(np.angle(L))), ls=ls, color=colour)
            _mark_margins(mag, ph, d["margins"], ls, colour)
        for ax in (mag, ph):
            if band:
                ax.axvspan(band[0], band[1], color="0.6", alpha=0.15, lw=0)
            ax.grid(True, which="both", alpha=0.3)
        mag.axhline(0.0, color="k", lw=0.6)
        ph.axhline(-180.0, color="k", lw=0.6)
        mag.set_title(_margin_title(name, loops[name]), fontsize=9)
        mag.legend(fontsize=7, loc="lower left")
        ph.set_xlabel("frequency [rad/s]")
    axes[0, 0].set_ylabel("|L| [dB]")
    axes[1, 0].set_ylabel("phase of L [deg]")
    shade = f"; grey: identify's validated band {band[0]:.3g}-{band[1]:.3g} rad/s" if band else ""
    fig.suptitle(
        "open loop L = C G (sampled, ZOH): solid tune's model, dashed the bench's "
        f"linearisation; GM at the -180 deg crossing, PM at |L| = 0 dB{shade}",
        fontsize=9,
    )
    return fig


def _mark_margins(mag: Any, ph: Any, m: dict[str, Any], ls: str, colour: str) -> None:
    """GM as a bar from |L| to 0 dB at the phase crossover; PM as a bar from -180 deg to the
    phase at the gain crossover."""
    if m.get("gain_margin_db") is not None and m.get("phase_crossover"):
        w = m["phase_crossover"]
        mag.plot([w, w], [-m["gain_margin_db"], 0.0], color=colour, ls=ls, lw=2.2, alpha=0.8)
        mag.plot([w], [-m["gain_margin_db"]], "o", color=colour, ms=4)
    if m.get("phase_margin_deg") is not None and m.get("gain_crossover"):
        w = m["gain_crossover"]
        ph.plot([w, w], [-180.0, -180.0 + m["phase_margin_deg"]], color=colour, ls=ls, lw=2.2,
                alpha=0.8)  # fmt: skip
        ph.plot([w], [-180.0 + m["phase_margin_deg"]], "o", color=colour, ms=4)


def _margin_title(name: str, per: dict[str, Any]) -> str:
    parts = []
    for key, what in (("model", "model"), ("linearised", "lin.")):
        if key in per:
            m = per[key]["margins"]
            parts.append(
                f"{what}: GM {_db(m.get('gain_margin_db'))} dB, PM {_db(m.get('phase_margin_deg'))}"
                " deg"
            )
    held = " (fixed at its exported gains)" if per.get("learning") else ""
    return f"{name}{held}\n" + "\n".join(parts)


def _db(x: Any) -> str:
    return "inf" if x is None else f"{x:.3g}"


def _fig_nyquist(loops: dict[str, dict[str, Any]]) -> Figure:

    names = list(loops)
    fig = Figure(figsize=(4.2 * len(names), 4.4), layout="constrained")
    axes = fig.subplots(1, len(names), squeeze=False)[0]
    theta = np.linspace(0, 2 * np.pi, 200)
    for ax, name in zip(axes, names, strict=True):
        colour = controller_colour(name)
        ax.plot(np.cos(theta), np.sin(theta), color="0.6", lw=0.7)
        ax.plot([-1], [0], "k+", ms=10, mew=1.5)
        for key, ls in (("model", "-"), ("linearised", "--")):
            if key not in loops[name]:
                continue
            d = loops[name][key]
            ax.plot(d["L"].real, d["L"].imag, ls=ls, color=colour, label=d["label"])
            m = d["margins"]
            if m.get("gain_margin_db") is not None:
                ax.plot([-(10 ** (-m["gain_margin_db"] / 20))], [0], "o", color=colour, ms=4)
            if m.get("phase_margin_deg") is not None:
                a = math.radians(-180.0 + m["phase_margin_deg"])
                ax.plot([math.cos(a)], [math.sin(a)], "s", color=colour, ms=4)
        ax.set_xlim(-3, 1)
        ax.set_ylim(-2, 2)
        ax.set_aspect("equal")
        ax.set_xlabel("Re L")
        ax.set_title(_margin_title(name, loops[name]), fontsize=9)
        ax.legend(fontsize=7, loc="lower left")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("Im L")
    fig.suptitle(
        "Nyquist plot near -1 (+): circle where the gain margin's crossing lies, square "
        "where the phase margin's (unit circle); solid tune's model, dashed the linearisation",
        fontsize=9,
    )
    return fig
