"""Figures of the ``bench`` stage: response, tracking error, valve command, loop period."""

from __future__ import annotations

from typing import Any

from matplotlib.figure import Figure

from hydrocli.stages.bench.summary import _fmt

__all__ = ["figures"]


def figures(artefact: Any) -> dict[str, Any]:
    """Response, tracking error and valve command of every controller, one figure each.

    Parameters
    ----------
    artefact : hydrocli.artefacts.Artefact
        The bench stage's artefact.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        Figure name -> figure (force in N, valve command in V, time in s).
    """

    names = [n for n in artefact.results.get("controllers", {}) if f"{n}/t" in artefact]
    figs: dict[str, Any] = {}
    for key, col, label in (
        ("response", "force", "force [N]"),
        ("tracking_error", "error", "error r - y [N]"),
        ("valve_command", "valve", "valve command [V]"),
    ):
        fig = Figure(figsize=(7, 4))
        ax = fig.add_subplot()
        for n in names:
            ax.plot(artefact[f"{n}/t"], artefact[f"{n}/{col}"], label=n, lw=1)
        if key == "response" and names:
            ax.plot(
                artefact[f"{names[0]}/t"],
                artefact[f"{names[0]}/command"],
                "k--",
                lw=0.8,
                label="command",
            )
            ax.text(
                0.99,
                0.03,
                _settling_note(artefact.results),
                transform=ax.transAxes,
                ha="right",
                va="bottom",
                fontsize=7,
                family="monospace",
                bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "0.8"},
            )
        ax.set_xlabel("t [s]")
        ax.set_ylabel(label)
        ax.set_title(f"bench ({artefact.results.get('target')}): {key.replace('_', ' ')}")
        ax.grid(True, alpha=0.3)
        if names:
            ax.legend()
        else:
            ax.text(0.5, 0.5, "no controller ran the whole profile (see the checks)",
                    transform=ax.transAxes, ha="center")  # fmt: skip
        figs[key] = fig
    timed = [n for n in names if f"{n}/period" in artefact]
    if timed:
        fig = Figure(figsize=(7, 4))
        ax = fig.add_subplot()
        for n in timed:
            ax.hist(artefact[f"{n}/period"][1:] * 1e3, bins=60, alpha=0.6, label=n)
        nominal = 1e3 / float(artefact.results.get("rate", 1e3))
        ax.axvline(nominal, color="k", ls="--", lw=0.8, label=f"nominal {nominal:g} ms")
        ax.set_xlabel("host loop period [ms]")
        ax.set_ylabel("samples")
        ax.set_yscale("log")
        ax.set_title(f"bench ({artefact.results.get('target')}): loop period")
        ax.legend()
        figs["loop_period"] = fig
    return figs


def _settling_note(results: dict[str, Any]) -> str:
    """First step's 2 % settling time per controller."""
    lines = ["first step, 2 % settling"]
    for row in results.get("table", []):
        lines.append(f"{row['controller']:>10}: {_fmt(row['settling_time_2'])} s")
    return "\n".join(lines)
