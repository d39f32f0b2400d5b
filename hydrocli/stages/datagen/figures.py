"""Figures of the ``datagen`` stage: the record's input and output (and, where the plant is
known, the experiment design against it)."""

from __future__ import annotations

from typing import Any

from matplotlib.figure import Figure

from hydrocli.stages.plotting import whole_and_zoom

__all__ = ["figures"]


def figures(artefact: Any) -> dict[str, Figure]:
    """The record's input and output (force in kN, plant input in V, time in s)."""
    t = artefact["t"]

    def force(ax: Any) -> None:
        if "command" in artefact:
            ax.step(
                t, artefact["command"] / 1e3, where="post", lw=0.5, color="0.6", label="command"
            )
        ax.plot(t, artefact["y"] / 1e3, lw=0.9, label="measured force")
        ax.legend(loc="upper right", fontsize=8)

    def plant_input(ax: Any) -> None:
        ax.step(t, artefact["u"], where="post", lw=0.7, color="C1")

    fig = whole_and_zoom(
        [(force, "force [kN]"), (plant_input, "plant input u [V]")],
        t,
        f"identification data ({artefact.results.get('source', '')})",
    )
    return {"input_output": fig}
