"""Figures of the ``identify`` stage: fits before and after preprocessing, the windows, the
residual tests, and the audit's Bode plot (data, model with its confidence band, and the
simulator's linearisation where the run is simulated)."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from hydrocli.stages.plotting import whole_and_zoom

__all__ = ["figures"]


def _fit_label(art: Any, model: str, window: str, conv: str) -> str:
    f = art.results.get("fit_percent", {}).get(model, {}).get(window, {}).get(conv)
    return f"{conv} IC, fit {f:.1f} %" if f is not None else f"{conv} IC"


def _fig_raw(art: Any) -> Figure:

    t = art["fit/raw_full/t"]
    key = next(k for k in art.data if k.startswith("fit/raw_full/y_hat_"))
    conv = key.rsplit("_", 1)[-1]

    def draw(ax: Any) -> None:
        ax.plot(t, art["fit/raw_full/y"], lw=0.8, color="k", label="measured")
        ax.plot(
            t,
            art[key],
            lw=0.8,
            color="C0",
            label="model from the raw record, " + _fit_label(art, "raw_oe_nls", "raw_full", conv),
        )
        ax.legend(fontsize=7, loc="upper right")

    return whole_and_zoom([(draw, "sensor voltage [V]")], t, "before preprocessing")


def _fig_windows(art: Any) -> Figure:

    fig = Figure(figsize=(8, 3.2))
    ax = fig.subplots()
    ax.plot(art["fit/raw_full/t"], art["fit/raw_full/y"], lw=0.7, color="k")
    pre = art.results.get("preprocessing", {})
    for name, color in (("estimation", "C0"), ("validation", "C1")):
        w = pre.get(name, {})
        ax.axvspan(w.get("start_s", 0), w.get("stop_s", 0), color=color, alpha=0.15, label=name)
    ax.set_title("select range: estimation and validation windows")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("sensor voltage [V]")
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    return fig


def _fig_fit(art: Any) -> Figure:

    src = art.results.get("model_source", "oe_nls")
    key = next(k for k in art.data if k.startswith("fit/estimation/y_hat_"))
    est_conv = key.rsplit("_", 1)[-1]
    t_est, t_val = art["fit/estimation/t"], art["fit/validation/t"]

    def estimation(ax: Any) -> None:
        ax.plot(t_est, art["fit/estimation/y"], lw=0.8, color="k", label="measured")
        ax.plot(t_est, art[key], lw=0.8, label=_fit_label(art, src, "estimation", est_conv))
        ax.legend(fontsize=7, loc="upper right")

    def validation(ax: Any) -> None:
        ax.plot(t_val, art["fit/validation/y"], lw=0.8, color="k", label="measured")
        for conv, style in (("carried", "-"), ("estimated", "--"), ("zero", ":")):
            ax.plot(
                t_val,
                art[f"fit/validation/y_hat_{conv}"],
                style,
                lw=0.8,
                label=_fit_label(art, src, "validation", conv),
            )
        ax.legend(fontsize=7, loc="upper right")

    return whole_and_zoom(
        [
            (estimation, "estimation window [V]", t_est),
            (validation, "validation window [V]", t_val),
        ],
        t_est,
        "fit after preprocessing (sensor voltage)",
    )


def _fig_residuals(art: Any) -> Figure:

    fig = Figure(figsize=(8, 6.5))
    ax0, ax1, ax2 = fig.subplots(3, 1)
    r = art.results.get("residuals", {}).get("validation", {})
    ax0.plot(art["fit/validation/t"], art["residuals/validation/e"], lw=0.7)
    ax0.set_title("validation residual (estimated IC)")
    ax0.set_ylabel("e [V]")
    lags, xl = art["residuals/validation/lags"], art["residuals/validation/xlags"]
    ax1.stem(lags, art["residuals/validation/autocorr"], basefmt=" ")
    ax2.stem(xl, art["residuals/validation/xcorr"], basefmt=" ")
    for ax, b, title in (
        (ax1, r.get("autocorr_bound"), "residual autocorrelation"),
        (ax2, r.get("xcorr_bound"), "input-residual cross-correlation"),
    ):
        if b is not None:
            ax.axhspan(-b, b, color="C2", alpha=0.15, label=f"{100 * r['confidence']:.0f} % bound")
        ax.set_title(title)
        ax.legend(fontsize=8, loc="upper right")
    ax2.set_xlabel("lag [samples]")
    fig.tight_layout()
    return fig


def figures(artefact: Any) -> dict[str, Figure]:
    """Fit before preprocessing, estimation/validation windows, fit after, residuals, audit.

    Parameters
    ----------
    artefact : hydrocli.artefacts.Artefact
        The identify stage's artefact.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        Figure name -> figure (sensor voltage in V, time in s).
    """
    out = {
        "fit_raw": _fig_raw(artefact),
        "windows": _fig_windows(artefact),
        "fit_windows": _fig_fit(artefact),
        "residuals": _fig_residuals(artefact),
    }
    if "audit/omega" in artefact.data:
        out["bode_audit"] = _fig_bode(artefact)
    return out


def _fig_bode(art: Any) -> Figure:
    """Bode plot of the data (Welch), the model with its 95 % band, and the linearisation."""

    a = art.results.get("audit", {})
    level = float((a.get("coherence") or {}).get("level", 0.5))
    fig = Figure(figsize=(8, 8))
    ax_m, ax_p, ax_c = fig.subplots(3, 1, sharex=True, height_ratios=(3, 3, 1.4))
    w = art["audit/omega"]
    wd, coh = art["audit/data/omega"], art["audit/data/coherence"]
    good = coh >= level
    for ax, key in ((ax_m, "magnitude"), (ax_p, "phase")):
        d = art[f"audit/data/{key}"]
        ax.plot(wd[good], d[good], ".", ms=3, color="0.45", label=f"data (coherence >= {level:g})")
        ax.plot(wd[~good], d[~good], ".", ms=2, color="0.8")
        if f"audit/linearisation/{key}" in art.data:
            ax.plot(
                w,
                art[f"audit/linearisation/{key}"],
                color="C3",
                lw=1.2,
                label="simulator's linearisation (truth)",
            )
        ax.plot(w, art[f"audit/model/{key}"], color="C0", lw=1.2, label="identified model")
        if f"audit/model/{key}_low" in art.data:
            ax.fill_between(
                w,
                art[f"audit/model/{key}_low"],
                art[f"audit/model/{key}_high"],
                color="C0",
                alpha=0.25,
                lw=0,
                label="model 95 % band",
            )
        band = a.get("band", {})
        ax.axvspan(w[0], band.get("low", w[0]), color="0.9", zorder=0)
        ax.axvspan(band.get("high", w[-1]), w[-1], color="0.9", zorder=0)
        wc = (a.get("crossover") or {}).get("model")
        if wc:
            ax.axvline(wc, color="C2", ls="--", lw=0.9, label=f"loop crossover {wc:.0f} rad/s")
        ax.set_xscale("log")
        ax.grid(True, which="both", alpha=0.3)
    band = a.get("band", {})
    ax_c.plot(wd, coh, ".-", ms=3, lw=0.6, color="0.35")
    ax_c.axhline(level, color="C1", ls="--", lw=0.9, label=f"level {level:g}")
    ax_c.axvspan(band.get("high", wd[-1]), max(w[-1], wd[-1]), color="0.9", zorder=0)
    ax_c.set_xscale("log")
    ax_c.set_ylim(0, 1.05)
    ax_c.grid(True, which="both", alpha=0.3)
    ax_c.legend(fontsize=7, loc="lower left")
    ax_m.set_ylabel("|G| [dB]")
    ax_p.set_ylabel("phase [deg]")
    ax_c.set_ylabel("coherence")
    ax_c.set_xlabel(
        f"frequency [rad/s] (grey: outside the validated band, top: {band.get('high_reason', '?')})"
    )
    dc = a.get("dc_gain", {})
    title = "identified model against " + (
        "the simulator's linearisation" if "linearisation" in dc else "the data"
    )
    if dc.get("ratio") is not None:
        title += f": static gain {dc['model']:.3g} vs {dc['linearisation']:.3g}"
    ax_m.set_title(title, fontsize=10)
    ax_m.legend(fontsize=7, loc="lower left")
    lo = np.nanmin(art["audit/model/magnitude"]) - 20
    ax_m.set_ylim(bottom=max(lo, ax_m.get_ylim()[0]))
    fig.tight_layout()
    return fig
