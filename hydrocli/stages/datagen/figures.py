"""Figures of the ``datagen`` stage: the record's input and output (and, where the plant is
known, the experiment design against it)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # imported where used: the stage's Params load without them
    from matplotlib.figure import Figure


__all__ = ["figures"]


def figures(artefact: Any) -> dict[str, Figure]:
    """Input and output of the record.

    Parameters
    ----------
    artefact : hydrocli.artefacts.Artefact
        The datagen stage's artefact.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        Figure name -> figure (force in kN, plant input in V, time in s).
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 5.5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    t = artefact["t"]
    if "command" in artefact:
        ax1.step(t, artefact["command"] / 1e3, where="post", lw=0.5, color="0.6", label="command")
    ax1.plot(t, artefact["y"] / 1e3, lw=0.9, label="measured force")
    ax1.set_ylabel("force [kN]")
    ax1.legend(loc="upper right", fontsize=8)
    ax1.set_title(f"identification data ({artefact.results.get('source', '')})")
    ax2.step(t, artefact["u"], where="post", lw=0.7, color="C1")
    ax2.set_ylabel("plant input u [V]")
    ax2.set_xlabel("time [s]")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return {"input_output": fig}
