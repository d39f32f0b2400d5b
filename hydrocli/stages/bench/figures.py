"""Figures of the ``bench`` stage: response, tracking error, valve command, loop period."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from hydrocli.stages.bench.summary import _fmt
from hydrocli.stages.plotting import controller_colour

__all__ = ["figures"]


def figures(artefact: Any) -> dict[str, Any]:
    """Response, tracking error and valve command of every controller, one figure each;
    with a prediction, the first step against it; with host timing, the loop period."""
    order = [row["controller"] for row in artefact.results.get("table", [])]
    order = order or list(artefact.results.get("controllers", {}))
    names = [n for n in order if f"{n}/t" in artefact]
    figs: dict[str, Any] = {}
    for key, col, label in (
        ("response", "force", "force [N]"),
        ("tracking_error", "error", "error r - y [N]"),
        ("valve_command", "valve", "valve command [V]"),
    ):
        fig = Figure(figsize=(7, 4))
        ax = fig.add_subplot()
        for n in names:
            c = controller_colour(n)
            ax.plot(artefact[f"{n}/t"], artefact[f"{n}/{col}"], label=n, lw=1, color=c)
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
            ax.legend(fontsize=8, loc="upper left")
        else:
            ax.text(0.5, 0.5, "no controller ran the whole profile (see the checks)",
                    transform=ax.transAxes, ha="center")  # fmt: skip
        figs[key] = fig
    predicted = [n for n in names if f"predicted/{n}/model" in artefact]
    if predicted:
        figs["versus_prediction"] = _fig_versus(artefact, predicted)
    timed = [n for n in names if f"{n}/period" in artefact]
    if timed:
        fig = Figure(figsize=(7, 4))
        ax = fig.add_subplot()
        for n in timed:
            ax.hist(artefact[f"{n}/period"][1:] * 1e3, bins=60, alpha=0.6, label=n,
                    color=controller_colour(n))  # fmt: skip
        nominal = 1e3 / float(artefact.results.get("rate", 1e3))
        ax.axvline(nominal, color="k", ls="--", lw=0.8, label=f"nominal {nominal:g} ms")
        ax.set_xlabel("host loop period [ms]")
        ax.set_ylabel("samples")
        ax.set_yscale("log")
        ax.set_title(f"bench ({artefact.results.get('target')}): loop period")
        ax.legend()
        figs["loop_period"] = fig
    return figs


def _on_t(artefact: Any, name: str, key: str) -> Any:
    """A prediction on the recorded samples (the prediction is per profile sample)."""
    y = artefact[f"predicted/{name}/{key}"]
    seq = artefact[f"{name}/seq"].astype(int)
    return y[seq.clip(0, len(y) - 1)]


def _fig_versus(artefact: Any, names: list[str]) -> Figure:
    """The first step per controller: the bench, tune's model and the linearisation, the
    settling band shaded and each settling time marked."""
    r = artefact.results
    f0, f1 = r["profile_forces"][0], r["profile_forces"][1]
    fig = Figure(figsize=(4.2 * len(names), 3.8), layout="constrained")
    axes = fig.subplots(1, len(names), squeeze=False, sharey=True)[0]
    for ax, n in zip(axes, names, strict=True):
        c = controller_colour(n)
        t, cmd = artefact[f"{n}/t"], artefact[f"{n}/command"]
        on = np.flatnonzero(cmd == f1)
        a = int(on[0]) if on.size else 0
        b = a + int(np.argmax(cmd[a:] != f1)) if np.any(cmd[a:] != f1) else t.size
        sl = slice(max(0, a - 5), b)
        step = r["controllers"][n].get("step") or {}
        p = r["predicted"][n]
        w = step.get("settling_band", 0.02) * abs(f1 - f0)
        ax.axhspan(f1 - w, f1 + w, color="0.6", alpha=0.2, lw=0)
        ax.plot(t[sl], artefact[f"{n}/force"][sl], color=c, lw=1.2, label="bench")
        for key, ls, what in (
            ("model", ":", "tune's model"),
            ("linearised", "--", "linearisation"),
        ):
            ax.plot(t[sl], _on_t(artefact, n, key)[sl], color=c, ls=ls, lw=1.0, label=what)
        for v, ls in ((step.get("settling_time"), "-"), (p["model"].get("settling_time"), ":"),
                      (p["linearised"].get("settling_time"), "--")):  # fmt: skip
            if v is not None and np.isfinite(v):
                ax.axvline(t[a] + v, color=c, ls=ls, lw=0.8)
        ax.plot(t[sl], cmd[sl], "k--", lw=0.6)
        ax.set_xlim(t[sl][0], min(t[sl][-1], t[a] + 3 * _longest(step, p)))
        ax.set_title(
            f"{n}: settling {_fmt(step.get('settling_time'))} s bench, "
            f"{_fmt(p['model'].get('settling_time'))} s predicted",
            fontsize=9,
        )
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    axes[0].set_ylabel("force [N]")
    fig.suptitle(
        f"first step {f0:g} -> {f1:g} N: the bench against tune's prediction (grey: the "
        "settling band; vertical lines: settling times)",
        fontsize=9,
    )
    return fig


def _longest(step: dict[str, Any], p: dict[str, Any]) -> float:
    vals = [step.get("settling_time"), p["model"].get("settling_time"),
            p["linearised"].get("settling_time")]  # fmt: skip
    finite = [float(v) for v in vals if v is not None and np.isfinite(v)]
    return max(finite) if finite else 1.0


def _settling_note(results: dict[str, Any]) -> str:
    """First step's settling time per controller, the bench's and tune's predicted."""
    pred = results.get("predicted") or {}
    lines = ["first step settling: bench / predicted"]
    for name, s in results.get("controllers", {}).items():
        step = s.get("step") or {}
        p = (pred.get(name) or {}).get("model") or {}
        lines.append(
            f"{name:>10}: {_fmt(step.get('settling_time'))} s / {_fmt(p.get('settling_time'))} s"
        )
    return "\n".join(lines)
