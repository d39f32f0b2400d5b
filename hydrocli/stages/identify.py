"""``identify``: fit the plant model G(s) (Eq. 13) to the datagen record; honest fit %.

What is identified.  The structured TF of Eq. 13 with a few free parameters.  The tuning stage
needs the *plant*, from the controller
output u [V] to the force-sensor voltage y = K_fF F [V], so that is the model fitted here --
with the parameters named in the manifest (``parameters:``, which wins) or else those the
orthogonal stage selected (``results["selected"]`` of its artefact), the rest fixed at the
linearisation of the manifest's bench (``from_physical(from_bench(bench))``).  A plain TF of
given orders is fitted alongside for comparison.

Estimators: (a) SVF equation-error least squares (:mod:`hydrocli.ident.svf`), then (b) the
output-error fit on the exact ZOH simulation (:mod:`hydrocli.ident.oe`) started from (a) (or
from the nominal values when (a) is not physical, or when ``start: nominal``).  Both are
reported with standard errors, 95 % intervals, iterations, cost and convergence.

Two passes: *raw* (the whole record, no preprocessing) and
*preprocessed* (estimation/validation windows, offset, filter, decimation as in the manifest).
Fit % is reported for every model, window and initial-condition convention (zero, carried over
from the record start, estimated); they differ a lot on a slow plant.  The artefact's
``model/num`` and ``model/den`` are the preprocessed output-error model (or, if it did not
converge, the SVF model, with a warning -- an error under ``require_convergence``).
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from matplotlib.figure import Figure
from pydantic import Field, field_validator, model_validator

from hydrocli.errors import InputError, StageError
from hydrocli.ident.estimate import Estimate
from hydrocli.ident.evaluate import Window, fit_table, simulate_window
from hydrocli.ident.fit import residual_analysis
from hydrocli.ident.model import GAIN_PARAMETERS, PlainTF, Structured
from hydrocli.ident.oe import OutputErrorNLS
from hydrocli.ident.preprocess import prepare
from hydrocli.ident.svf import SVFLeastSquares
from hydrocli.manifest import StageConfig, Strict
from hydrocli.plant.linear import LinearModel, from_physical
from hydrocli.stages.base import Dataset, StageContext, StageOutput
from hydrocli.stages.physics import plant_params
from hydrocli.units import AngularSpeed, Duration, Quantity

__all__ = ["REQUIRES", "TimeWindow", "Svf", "Plain", "Params", "run", "figures"]

REQUIRES = ("datagen",)


class TimeWindow(Strict):
    """A time window of the record (times in s from the record start)."""

    start: Quantity("s", nonneg=True) = Field(0.0, description="window start")  # type: ignore[valid-type]
    stop: Duration | None = Field(None, description="window end (default: end of record)")

    @model_validator(mode="after")
    def _order(self) -> TimeWindow:
        if self.stop is not None and self.stop <= self.start:
            raise ValueError(f"stop ({self.stop} s) must be after start ({self.start} s)")
        return self


class Svf(Strict):
    """The state-variable filter of the SVF equation-error estimator."""

    kind: Literal["poisson", "butterworth"] = Field("poisson", description="SVF filter family")
    cutoff: AngularSpeed = Field(30.0, description="filter corner lambda")
    order: int | None = Field(None, ge=1, le=8, description="filter order (default: model order)")


class Plain(Strict):
    """Orders of the plain transfer function fitted for comparison."""

    nb: int = Field(2, ge=0, description="numerator order")
    na: int = Field(4, ge=1, description="denominator order")


class Params(StageConfig):
    """Manifest keys of the ``identify`` stage."""

    parameters: list[str] | None = Field(
        None, description="LinearModel parameters to identify (default: the orthogonal selection)"
    )
    valve_time_constant: Quantity("s", nonneg=True) | None = Field(  # type: ignore[valid-type]
        None,
        description="known spool lag added to Eq. 13 (default: bench.valve.time_constant; "
        "0 = Eq. 13 exactly, a pure-gain valve)",
    )
    fixed: dict[str, float] = Field(
        default_factory=dict,
        description="override nominal values of model parameters (SI), e.g. from a datasheet",
    )
    # TODO(issue 13): derive from the record (e.g. first and second half)
    estimation: TimeWindow = Field(
        TimeWindow(start=0.0, stop=5.0), description="estimation window of the record"
    )
    validation: TimeWindow = Field(
        TimeWindow(start=5.0, stop=None), description="validation window of the record"
    )
    offset: Literal["none", "initial", "mean"] = Field(
        "none", description="offset removal: none, first-sample values, or estimation means"
    )
    lowpass: AngularSpeed | None = Field(None, description="zero-phase low-pass corner")
    lowpass_order: int = Field(4, ge=1, le=10, description="Butterworth order of the low-pass")
    decimate: int = Field(1, ge=1, le=100, description="keep one sample in this many")
    svf: Svf = Field(Svf(), description="state-variable filter of the equation-error fit")
    initial: Literal["estimated", "zero", "carried"] = Field(
        "estimated", description="initial-condition convention during the output-error fit"
    )
    start: Literal["svf", "nominal"] = Field("svf", description="output-error start values")
    max_nfev: int = Field(200, ge=1, description="residual evaluations allowed")
    plain_tf: Plain | None = Field(Plain(), description="plain TF fitted for comparison")
    residual_lags: int = Field(25, ge=1, description="lags of the residual correlation tests")
    require_convergence: bool = Field(False, description="fail unless the OE fit converged")
    closed_loop_fit: bool = Field(
        True, description="also fit Eq. 13 from force command to force (closed-loop data)"
    )

    @field_validator("fixed")
    @classmethod
    def _fixed_known(cls, v: dict[str, float]) -> dict[str, float]:
        fields = list(LinearModel.__dataclass_fields__)
        bad = [n for n in v if n not in fields]
        if bad:
            raise ValueError(f"unknown parameter(s) {bad}; known: {fields}")
        return v

    @field_validator("parameters")
    @classmethod
    def _known(cls, v: list[str] | None) -> list[str] | None:
        if v is None:
            return v
        if not v:
            raise ValueError("name at least one parameter")
        fields = list(LinearModel.__dataclass_fields__)
        bad = [n for n in v if n not in fields]
        if bad:
            raise ValueError(f"unknown parameter(s) {bad}; known: {fields}")
        if len(set(v)) != len(v):
            raise ValueError("a parameter is listed twice")
        gains = [n for n in v if n in GAIN_PARAMETERS]
        if len(gains) > 1:
            raise ValueError(f"{gains} enter G(s) only through one gain: identify at most one")
        return v


# --------------------------------------------------------------------------- run
def run(params: Params, ctx: StageContext) -> StageOutput:
    """Identify the plant model from the datagen record.

    Parameters
    ----------
    params : Params
        The stage's manifest keys.
    ctx : hydrocli.stages.base.StageContext
        ``ctx.inputs["datagen"]`` is the record (t [s], u [V], y [N]); ``ctx.inputs`` may also
        hold the orthogonal stage's parameter selection; ``ctx.bench`` gives the nominal model
        and the sensor gain [V/N].

    Returns
    -------
    hydrocli.stages.base.StageOutput
        Datasets of the identified models (``model*/num``, ``den``, ``poles``/``zeros`` [rad/s]),
        of the fits per window (``fit/<window>/...`` [V]) and of the residuals; ``results``
        with the identified parameters (SI), fit percentages, estimator details and warnings.

    Raises
    ------
    hydrocli.errors.InputError
        If the windows do not fit the record or no parameters to identify are known.
    hydrocli.errors.StageError
        If ``require_convergence`` is set and the output-error fit did not converge.
    """
    dg = ctx.inputs["datagen"]
    K_fF = ctx.bench.sensor.gain
    t, u, y = (np.asarray(dg[k], float) for k in ("t", "u", "y"))
    y = y * K_fF  # the plant model's output is the sensor voltage
    dt = float(t[1] - t[0])
    free, source, warnings = _free_parameters(params, ctx)
    nominal = from_physical(plant_params(ctx.bench, ctx.inputs)).with_(**params.fixed)
    tau_v = (
        ctx.bench.valve.time_constant
        if params.valve_time_constant is None
        else params.valve_time_constant
    )
    structure = Structured(nominal, tuple(free), tau_v)
    try:
        prep = prepare(
            t,
            u,
            y,
            (params.estimation.start, params.estimation.stop),
            (params.validation.start, params.validation.stop),
            params.offset,
            params.lowpass,
            params.lowpass_order,
            params.decimate,
        )
    except ValueError as exc:
        raise InputError(f"stages.identify: {exc}") from None
    full = slice(0, t.size)
    raw = _identify(structure, params, u, y, dt, full, warnings, "raw")
    pre = _identify(structure, params, prep.u, prep.y, prep.dt, prep.estimation, warnings, "")
    final, model_source = _choose(pre, params, warnings)
    plain = _plain(params, prep, structure.num_den(pre["oe"].values), warnings)

    models = {
        "nominal": structure.num_den(structure.theta0),
        "svf_ls": pre["svf_tf"],
        "oe_nls": pre["oe_tf"],
        "raw_oe_nls": raw["oe_tf"],
    }
    if plain is not None:
        models["plain_tf"] = plain["oe_tf"]
    windows = {
        "raw_full": Window(u, y, dt, full),
        "raw_estimation": Window(u, y, dt, _rescale(prep.estimation, params.decimate)),
        "raw_validation": Window(u, y, dt, _rescale(prep.validation, params.decimate)),
        "estimation": Window(prep.u, prep.y, prep.dt, prep.estimation),
        "validation": Window(prep.u, prep.y, prep.dt, prep.validation),
    }
    table = fit_table(models, windows)
    final_tf = final.num_den()[0], structure.valve_factor(final.num_den()[1])
    ds = _model_datasets("model", *final_tf, "identified plant G(s), u [V] -> sensor [V]")
    ds |= _model_datasets("model_svf", *_num_den(pre["svf_tf"]), "SVF equation-error model")
    ds |= _model_datasets(
        "model_raw", *_num_den(raw["oe_tf"]), "output-error model on the raw record"
    )
    if plain is not None:
        ds |= _model_datasets("model_plain", *_num_den(plain["oe_tf"]), "plain TF, output error")
    ds |= _fit_datasets(
        {"raw_full": raw["oe_tf"], "estimation": final_tf, "validation": final_tf},
        windows,
        params.initial,
    )
    resid = {}
    for name in ("estimation", "validation"):
        w = windows[name]
        e = w.y_win - simulate_window(*final_tf, w, "estimated")
        ra = residual_analysis(e, w.u[w.sl], params.residual_lags)
        resid[name] = {k: v for k, v in ra.items() if np.ndim(v) == 0}
        for key in ("lags", "autocorr", "xlags", "xcorr"):
            ds[f"residuals/{name}/{key}"] = Dataset(ra[key], "", f"{key} of the {name} residuals")
        ds[f"residuals/{name}/e"] = Dataset(e, "V", f"residual y - y_hat ({name}, estimated IC)")
    _collinearity(pre["oe"], warnings)
    if resid["validation"]["autocorr_outside"] > 0.01 * params.residual_lags + 1:
        pre["oe"].notes.append(
            "validation residuals are not white (autocorrelation outside the 99 % bound): the "
            "model misses dynamics or nonlinearity, and the standard errors, which assume white "
            "residuals, understate the real uncertainty"
        )
    results = {
        "parameters": dict(zip(free, map(float, [getattr(final, n) for n in free]), strict=True)),
        "model": final.as_dict(),
        "model_source": model_source,
        "structure": "Eq. 13" + (f" x 1/({tau_v:g} s + 1) (valve lag)" if tau_v > 0 else ""),
        "valve_time_constant": tau_v,
        "free": list(free),
        "parameters_source": source,
        "nominal_parameters": {n: float(getattr(nominal, n)) for n in free},
        "io": "u = controller output [V] -> y = K_fF * force [V]",
        "sample_time": prep.dt,
        "estimators": {
            "svf_ls": pre["svf"].as_dict(),
            "oe_nls": pre["oe"].as_dict(),
            "raw_svf_ls": raw["svf"].as_dict(),
            "raw_oe_nls": raw["oe"].as_dict(),
        },
        "oe_start": pre["start"],
        "initial": params.initial,
        "fit_percent": table,
        "fit_percent_final": table["oe_nls" if model_source == "oe_nls" else "svf_ls"],
        "preprocessing": prep.record,
        "residuals": resid,
        "dc_gain": _dc_gain(*final_tf),
        "warnings": warnings,
    }
    closed = _closed_loop(params, structure, dg, t, y, K_fF, warnings)
    if closed is not None:
        results["closed_loop"] = closed
    if plain is not None:
        results["estimators"]["plain_tf_svf"] = plain["svf"].as_dict()
        results["estimators"]["plain_tf_oe"] = plain["oe"].as_dict()
    return StageOutput(ds, results)


def _free_parameters(params: Params, ctx: StageContext) -> tuple[list[str], str, list[str]]:
    """Manifest ``parameters`` win; else the orthogonal selection; else an error."""
    warnings: list[str] = []
    if params.parameters is not None:
        return list(params.parameters), "manifest", warnings
    orth = ctx.inputs.get("orthogonal")
    if orth is None:
        raise InputError(
            "stages.identify: no parameters to identify: set stages.identify.parameters, or add "
            "the orthogonal artefact to stages.identify.reads"
        )
    selected = list(orth.results.get("selected") or [])
    fields = LinearModel.__dataclass_fields__
    free: list[str] = []
    for n in selected:
        if n not in fields:
            warnings.append(f"orthogonal selection {n!r} is not a model parameter: skipped")
        elif n in GAIN_PARAMETERS and any(f in GAIN_PARAMETERS for f in free):
            warnings.append(f"{n} is confounded with {free} through the gain: kept at nominal")
        else:
            free.append(n)
    if not free:
        raise InputError(
            f"{orth.path}: the orthogonal artefact selects no usable parameter ({selected}); "
            "set stages.identify.parameters"
        )
    return free, "orthogonal", warnings


def _identify(structure, params, u, y, dt, est: slice, warnings, tag) -> dict[str, Any]:
    """SVF then output error on the window ``est`` of the record (u, y from its start)."""
    try:
        svf = SVFLeastSquares(structure, params.svf.kind, params.svf.cutoff, params.svf.order)
        svf.fit(u[est], y[est], dt)
    except ValueError as exc:
        raise InputError(f"stages.identify: {exc}") from None
    e_svf = svf.estimate_
    usable = bool(np.all(np.isfinite(e_svf.values)) and np.all(e_svf.values > 0))
    theta0 = e_svf.values if (params.start == "svf" and usable) else structure.theta0
    start = "svf" if (params.start == "svf" and usable) else "nominal"
    if params.start == "svf" and not usable:
        warnings.append(f"{tag or 'preprocessed'}: SVF estimate not physical; OE from nominal")
    oe = OutputErrorNLS(structure, params.initial, params.max_nfev)
    oe.fit(u[: est.stop], y[est], dt, theta0, start=est.start)
    if not oe.estimate_.converged:
        warnings.append(
            f"{tag or 'preprocessed'}: output-error fit did not converge ({oe.estimate_.message})"
        )
    return {
        "svf": e_svf,
        "oe": oe.estimate_,
        "svf_tf": (svf.num_, svf.den_),
        "oe_tf": (oe.num_, oe.den_),
        "start": start,
        "structure": structure,
    }


def _closed_loop(params: Params, structure, dg, t, y, K_fF, warnings) -> dict | None:
    """Eq. 13 fitted from the force command (as sensor volts) to the force.  That is the closed
    loop's response, not the plant's, so it is reported beside the plant model, never used as
    it."""
    if not params.closed_loop_fit or "command" not in getattr(dg, "data", {}):
        return None
    r = np.asarray(dg["command"], float) * K_fF
    prep = prepare(
        t,
        r,
        y,
        (params.estimation.start, params.estimation.stop),
        (params.validation.start, params.validation.stop),
        params.offset,
        params.lowpass,
        params.lowpass_order,
        params.decimate,
    )
    fit = _identify(
        structure, params, prep.u, prep.y, prep.dt, prep.estimation, warnings, "closed loop"
    )
    windows = {
        name: Window(prep.u, prep.y, prep.dt, getattr(prep, name))
        for name in ("estimation", "validation")
    }
    e = fit["oe"]
    return {
        "io": "force command K_fF r [V] -> K_fF F [V] (closed loop)",
        "parameters": dict(zip(e.names, map(float, e.values), strict=True)),
        "estimator": e.as_dict(),
        "fit_percent": fit_table({"oe_nls": fit["oe_tf"]}, windows)["oe_nls"],
        "num": fit["oe_tf"][0].tolist(),
        "den": fit["oe_tf"][1].tolist(),
    }


def _plain(params: Params, prep, start: tuple, warnings: list[str]) -> dict | None:
    """Plain TF of the manifest's orders: SVF, then OE started from the structured OE model."""
    if params.plain_tf is None:
        return None
    p = PlainTF(params.plain_tf.nb, params.plain_tf.na)
    est = prep.estimation
    svf = SVFLeastSquares(
        p, params.svf.kind, params.svf.cutoff, max(params.svf.order or 0, p.na) or None
    )
    svf.fit(prep.u[est], prep.y[est], prep.dt)
    num, den = _pad_order(start[0], start[1], p.na, prep.dt)
    if p.nb >= num.size - 1 and p.na >= den.size - 1:
        theta0 = p.theta_of(num, den)
    else:
        theta0 = svf.estimate_.values
    # six correlated coefficients need more evaluations than two physical parameters
    oe = OutputErrorNLS(p, params.initial, 3 * params.max_nfev)
    oe.fit(prep.u[: est.stop], prep.y[est], prep.dt, theta0, start=est.start)
    if not oe.estimate_.converged:
        warnings.append(f"plain TF: output-error fit did not converge ({oe.estimate_.message})")
    return {"svf": svf.estimate_, "oe": oe.estimate_, "oe_tf": (oe.num_, oe.den_)}


def _pad_order(num: np.ndarray, den: np.ndarray, na: int, dt: float) -> tuple:
    """Raise the denominator to order ``na`` with lags a decade above the Nyquist frequency.

    The start model of a plain TF of higher order than the structure (Eq. 13 without the
    valve lag is third order, the default plain TF fourth): the extra poles are far outside
    the data's band, so the start model's response is the structure's, with every
    coefficient non-zero (a zero leading coefficient would drop the order in the fit).
    """
    tau = dt / (10.0 * np.pi)
    while den.size - 1 < na:
        den = np.polymul(den, [tau, 1.0])
    return num, den


def _collinearity(e: Estimate, warnings: list[str], limit: float = 0.99) -> None:
    """Warn when two parameters are nearly collinear: the data fix mainly a combination."""
    c = e.correlation
    for i in range(len(e.names)):
        for j in range(i + 1, len(e.names)):
            if np.isfinite(c[i, j]) and abs(c[i, j]) > limit:
                warnings.append(
                    f"{e.names[i]} and {e.names[j]} are nearly collinear (correlation "
                    f"{c[i, j]:+.4f}): these data determine mainly their combination"
                )


def _choose(pre: dict, params: Params, warnings: list[str]) -> tuple[LinearModel, str]:
    s: Structured = pre["structure"]
    if pre["oe"].converged:
        return s.model(pre["oe"].values), "oe_nls"
    if params.require_convergence:
        raise StageError(
            f"identify: the output-error fit did not converge ({pre['oe'].message}); raise "
            "stages.identify.max_nfev or check the data (require_convergence is set)"
        )
    values = pre["svf"].values
    if np.all(np.isfinite(values)) and np.all(values > 0):
        warnings.append("model/* is the SVF estimate because the output-error fit did not converge")
        return s.model(values), "svf_ls"
    warnings.append("model/* is the nominal model: neither estimator gave a usable result")
    return s.nominal, "nominal"


def _rescale(sl: slice, factor: int) -> slice:
    return slice(sl.start * factor, sl.stop * factor)


def _dc_gain(num: np.ndarray, den: np.ndarray) -> float | None:
    return float(num[-1] / den[-1]) if den[-1] != 0 else None


def _pairs(z: np.ndarray) -> np.ndarray:
    z = np.sort_complex(np.asarray(z, complex))
    return np.c_[z.real, z.imag] if z.size else np.zeros((0, 2))


def _num_den(tf: Any) -> tuple[np.ndarray, np.ndarray]:
    num, den = tf  # a (numerator, denominator) pair, highest power of s first
    return num, den


def _model_datasets(prefix: str, num, den, what: str) -> dict[str, Dataset]:
    num, den = np.asarray(num, float), np.asarray(den, float)
    out = {
        f"{prefix}/num": Dataset(num, "", f"{what}: numerator, highest power of s first"),
        f"{prefix}/den": Dataset(den, "", f"{what}: denominator, highest power of s first"),
        f"{prefix}/poles": Dataset(_pairs(np.roots(den)), "rad/s", f"{what}: poles [re, im]"),
        f"{prefix}/zeros": Dataset(_pairs(np.roots(num)), "rad/s", f"{what}: zeros [re, im]"),
    }
    dc = _dc_gain(num, den)
    out[f"{prefix}/dc_gain"] = Dataset(
        np.float64(np.nan if dc is None else dc), "V/V", f"{what}: static gain"
    )
    return out


def _fit_datasets(tfs: dict, windows: dict[str, Window], initial: str) -> dict[str, Dataset]:
    ds: dict[str, Dataset] = {}
    for name, tf in tfs.items():
        w = windows[name]
        t = (np.arange(w.sl.start, w.sl.stop)) * w.dt
        ds[f"fit/{name}/t"] = Dataset(t, "s", f"time of the {name} window")
        ds[f"fit/{name}/y"] = Dataset(w.y_win, "V", f"measured sensor voltage ({name})")
        convs = ("zero", "carried", "estimated") if name == "validation" else (initial,)
        for conv in convs:
            which = "raw-record model" if name.startswith("raw") else "final model"
            ds[f"fit/{name}/y_hat_{conv}"] = Dataset(
                simulate_window(*_num_den(tf), w, conv), "V", f"{which} output ({name}, {conv} IC)"
            )
    return ds


# --------------------------------------------------------------------------- figures
def _fit_label(art: Any, model: str, window: str, conv: str) -> str:
    f = art.results.get("fit_percent", {}).get(model, {}).get(window, {}).get(conv)
    return f"{conv} IC, fit {f:.1f} %" if f is not None else f"{conv} IC"


def _fig_raw(art: Any) -> Figure:
    fig = Figure(figsize=(8, 3.5))
    ax = fig.subplots()
    t = art["fit/raw_full/t"]
    ax.plot(t, art["fit/raw_full/y"], lw=0.8, color="k", label="measured")
    key = next(k for k in art.data if k.startswith("fit/raw_full/y_hat_"))
    conv = key.rsplit("_", 1)[-1]
    ax.plot(
        t,
        art[key],
        lw=0.8,
        color="C0",
        label="model from the raw record, " + _fit_label(art, "raw_oe_nls", "raw_full", conv),
    )
    ax.set_title("before preprocessing")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("sensor voltage [V]")
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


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
    fig = Figure(figsize=(8, 6))
    ax1, ax2 = fig.subplots(2, 1)
    src = art.results.get("model_source", "oe_nls")
    key = next(k for k in art.data if k.startswith("fit/estimation/y_hat_"))
    conv = key.rsplit("_", 1)[-1]
    ax1.plot(art["fit/estimation/t"], art["fit/estimation/y"], lw=0.8, color="k", label="measured")
    ax1.plot(
        art["fit/estimation/t"], art[key], lw=0.8, label=_fit_label(art, src, "estimation", conv)
    )
    ax1.set_title("estimation window")
    ax2.plot(art["fit/validation/t"], art["fit/validation/y"], lw=0.8, color="k", label="measured")
    for conv, style in (("carried", "-"), ("estimated", "--"), ("zero", ":")):
        ax2.plot(
            art["fit/validation/t"],
            art[f"fit/validation/y_hat_{conv}"],
            style,
            lw=0.8,
            label=_fit_label(art, src, "validation", conv),
        )
    ax2.set_title("validation window")
    for ax in (ax1, ax2):
        ax.set_ylabel("sensor voltage [V]")
        ax.legend(fontsize=8, loc="upper right")
        ax.grid(True, alpha=0.3)
    ax2.set_xlabel("time [s]")
    fig.tight_layout()
    return fig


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
    """Fit before preprocessing, estimation/validation windows, fit after, residuals.

    Parameters
    ----------
    artefact : hydrocli.artefacts.Artefact
        The identify stage's artefact.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        Figure name -> figure (sensor voltage in V, time in s).
    """
    return {
        "fit_raw": _fig_raw(artefact),
        "windows": _fig_windows(artefact),
        "fit_windows": _fig_fit(artefact),
        "residuals": _fig_residuals(artefact),
    }
