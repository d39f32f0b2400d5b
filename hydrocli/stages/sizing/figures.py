"""The sizing stage's figure: every design check's margin, pass in green, fail in red."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

__all__ = ["figures"]


def figures(art: Any) -> dict[str, Figure]:
    """A check chart: each design check's margin relative to its limit."""
    r = art.results
    checks = r["checks"]
    fig = Figure(figsize=(8, 0.5 * len(checks) + 1.5), layout="constrained")
    ax = fig.add_subplot()
    # a margin relative to a limit of 0 (the valve's drop must be positive) has no size: no bar
    rel = [
        100 * c["margin"] / abs(c["limit"]) if c["limit"] and c["margin"] is not None else 0.0
        for c in checks
    ]
    labels = [
        f"{m:+.0f} %" if c["limit"] else ("passes" if c["passed"] else "FAILS") + " (limit 0)"
        for c, m in zip(checks, rel, strict=True)
    ]
    colors = ["tab:green" if c["passed"] else "tab:red" for c in checks]
    y = np.arange(len(checks))
    ax.barh(y, rel, color=colors)
    ax.set_yticks(y, [c["name"].replace("_", " ") for c in checks])
    ax.axvline(0, color="k", lw=0.8)
    ax.invert_yaxis()
    ax.set_xlabel("margin relative to limit [%]  (negative = check fails)")
    for yi, m, label in zip(y, rel, labels, strict=True):
        ax.annotate(
            label,
            (m, yi),
            xytext=(4 if m >= 0 else -4, 0),
            textcoords="offset points",
            va="center",
            ha="left" if m >= 0 else "right",
            fontsize=8,
        )
    ax.set_title(
        f"Sizing checks, D = {r['bore'] * 1e3:.0f} mm, d = {r['rod'] * 1e3:.0f} mm\n"
        f"p_L at max load = {r['max_load_pressure'] * 1e-6:.2f} MPa",
        fontsize=10,
    )
    ax.margins(x=0.15)
    return {"checks": fig}
