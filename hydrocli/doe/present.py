"""Presenting an orthogonal-test result: the K/k/R table as text and Markdown, the main-effects
plot and the overlaid step responses.  Everything here reads only the stage's ``results`` (and,
for figures, its artefact), so it works on a fresh run and on an artefact read back.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hydrocli.doe.responses import UNSTABLE

__all__ = ["format_table", "summary_markdown", "main_effects", "step_responses"]


def format_table(results: dict[str, Any], response: str | None = None) -> str:
    """The K/k/R table of one response (default ``rank_by``) as text.

    Parameters
    ----------
    results : dict
        The orthogonal stage's ``results``.
    response : str, optional
        Response to show (default the one the factors are ranked by).

    Returns
    -------
    str
    """
    resp = response or results["rank_by"]
    entry = results["responses"][resp]
    names = list(entry["R"])
    nlev = max(len(v) for v in entry["K"].values())
    width = max(10, *(len(n) + 2 for n in names))
    lines = [
        f"range analysis of {resp}"
        + (f" [{entry['unit']}]" if entry["unit"] else "")
        + f" ({entry['n_valid']} runs)",
        " " * 6 + "".join(f"{n:>{width}}" for n in names),
    ]
    for key in ("K", "k"):
        for i in range(nlev):
            row = [entry[key][n][i] if i < len(entry[key][n]) else None for n in names]
            lines.append(f"{key}{i + 1:<5}" + "".join(_fmt(v, width) for v in row))
    lines.append(f"{'R':<6}" + "".join(_fmt(entry["R"][n], width) for n in names))
    lines.append(f"{'best':<6}" + "".join(f"{entry['best_level'][n]:>{width}}" for n in names))
    lines.append(f"ranking: {' > '.join(entry['ranking'])}")
    an = entry.get("anova") or {}
    if "contribution" in an:
        lines.append(
            "ANOVA: "
            + ", ".join(
                f"{n} {an['contribution'][n]:.1f} %"
                + (" (pooled)" if n in an["pooled"] else _fmt_f(an["F"][n]))
                for n in names
            )
            + f"; error dof {an['dof_error']}"
        )
    elif an:
        lines.append(f"ANOVA skipped: {an.get('skipped')}")
    lines.append(f"selected: {', '.join(results['selected'])}")
    lines += [f"warning: {w}" for w in results.get("warnings", [])]
    return "\n".join(lines)


def summary_markdown(art: Any) -> str:
    """Markdown summary of the orthogonal stage.

    Design, K/k/R table and ANOVA of the ranking response, ranking and selection, flagged runs
    and warnings.

    Parameters
    ----------
    art : hydrocli.artefacts.Artefact
        The orthogonal stage's artefact.

    Returns
    -------
    str
    """
    r = art.results
    resp = r["rank_by"]
    e = r["responses"][resp]
    names = [str(n) for n in art["design/factors"]]  # results come back with sorted keys
    unit = f" [{e['unit']}]" if e["unit"] else ""
    lines = [
        f"# Orthogonal test ({r.get('array', 'table')}, {r['runs']} runs, {r['mode']})",
        "",
        f"## Range analysis of {resp}{unit}",
        "",
        "| | " + " | ".join(names) + " |",
        "|---|" + "---:|" * len(names),
    ]
    nlev = max(len(v) for v in e["K"].values())
    for key in ("K", "k"):
        for i in range(nlev):
            cells = [e[key][n][i] if i < len(e[key][n]) else None for n in names]
            lines.append(f"| {key}{i + 1} | " + " | ".join(_md(v) for v in cells) + " |")
    lines.append("| R | " + " | ".join(_md(e["R"][n]) for n in names) + " |")
    lines.append("| best level | " + " | ".join(str(e["best_level"][n]) for n in names) + " |")
    lines += [
        "",
        f"Ranking: {' > '.join(r['ranking'])}; selected for identification: "
        f"**{', '.join(r['selected'])}**"
        + (
            f" ({', '.join(r['not_selected_confounded'])} skipped: gain-only, confounded)"
            if r.get("not_selected_confounded")
            else ""
        ),
    ]
    an = e.get("anova") or {}
    if "contribution" in an:
        lines += ["", "| ANOVA | SS | F | p | contribution % |", "|---|---:|---:|---:|---:|"]
        for n in names:
            pooled = n in an["pooled"]
            lines.append(
                f"| {n}{' (pooled)' if pooled else ''} | {_md(an['SS'][n])} | "
                f"{_md(an['F'][n])} | {_md(an['p'][n])} | {an['contribution'][n]:.1f} |"
            )
        lines.append(f"| error | {_md(an['SS_error'])} | dof {an['dof_error']} | | |")
    elif an:
        lines += ["", f"ANOVA skipped: {an.get('skipped')}"]
    for k, runs in (r.get("flags") or {}).items():
        if runs:
            lines.append(f"\n{k.replace('_', ' ')} runs: {', '.join(map(str, runs))}")
    lines += [f"\nWarning: {w}" for w in r.get("warnings", [])]
    return "\n".join(lines) + "\n"


def _md(v: float | None) -> str:
    return "-" if v is None else f"{v:.4g}"


def _fmt(v: float | None, width: int) -> str:
    return f"{'nan':>{width}}" if v is None else f"{v:>{width}.5g}"


def _fmt_f(F: float | None) -> str:
    return "" if F is None else f" (F {F:.3g})"


def main_effects(art: Any) -> Any:
    """Mean response per level of each factor (one panel per factor).

    Parameters
    ----------
    art : hydrocli.artefacts.Artefact
        The orthogonal stage's artefact.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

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
    """All runs' closed-loop step responses overlaid (unstable runs in grey).

    Parameters
    ----------
    art : hydrocli.artefacts.Artefact
        The orthogonal stage's artefact.

    Returns
    -------
    matplotlib.figure.Figure
        Sensor voltage [V] against time [s].
    """
    from matplotlib.figure import Figure

    t, y = np.asarray(art["step/t"]), np.asarray(art["step/y"], dtype=float)
    r = float(art["step/r"])
    flags = np.asarray(art["runs/flags"])
    settle = np.asarray(art["runs/settling_time"], dtype=float)
    # Show the transients: up to twice the slowest settling time of the runs that settle.
    t_end = min(float(t[-1]), 2.0 * np.nanmax(settle)) if np.isfinite(settle).any() else t[-1]
    k_end = int(np.searchsorted(t, t_end, side="right"))
    t, y = t[:k_end], y[:, :k_end]  # draw only what is shown
    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.subplots()
    for i, row in enumerate(y):
        if flags[i] & UNSTABLE:
            ax.plot(
                t, row, lw=0.5, color="0.6", alpha=0.5, zorder=1, label=f"run {i + 1} (unstable)"
            )
        else:
            ax.plot(t, row, lw=0.9, zorder=2, label=f"run {i + 1}")
    ax.axhline(r, color="k", lw=0.8, ls=":")
    ax.axhspan(0.98 * r, 1.02 * r, color="k", alpha=0.06, lw=0, label="2 % band")
    ax.set_xlim(0, t_end)
    ax.set_ylim(-0.2 * abs(r), 1.8 * abs(r))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("sensor output [V]")
    ax.set_title(f"Closed-loop step responses of the {art.results['array']} runs", fontsize=10)
    ax.legend(fontsize=6, ncol=2 if len(y) > 10 else 1, loc="lower right")
    ax.grid(alpha=0.3)
    return fig
