"""Identify's validation: the windows every model is simulated on (raw record, estimation and
validation windows), the models' fit table, the residual tests of the final model, and the
datasets of the models, their fits and their residuals."""

from __future__ import annotations

import numpy as np

from hydrocli.ident.evaluate import Window, simulate_window
from hydrocli.ident.fit import residual_analysis
from hydrocli.ident.model import Structured
from hydrocli.ident.preprocess import Prepared
from hydrocli.stages.base import Dataset
from hydrocli.stages.identify.estimation import Fits, Record
from hydrocli.stages.identify.params import Params


def windows(rec: Record, prep: Prepared, params: Params) -> dict[str, Window]:
    """The raw record's windows (whole, estimation, validation) and the preprocessed ones."""
    u, y, dt = rec.u, rec.y, rec.dt
    return {
        "raw_full": Window(u, y, dt, slice(0, rec.t.size)),
        "raw_estimation": Window(u, y, dt, _rescale(prep.estimation, params.decimate)),
        "raw_validation": Window(u, y, dt, _rescale(prep.validation, params.decimate)),
        "estimation": Window(prep.u, prep.y, prep.dt, prep.estimation),
        "validation": Window(prep.u, prep.y, prep.dt, prep.validation),
    }


def _rescale(sl: slice, factor: int) -> slice:
    return slice(sl.start * factor, sl.stop * factor)


def models(structure: Structured, fits: Fits) -> dict:
    """Every model of the fit table, as (num, den)."""
    out = {
        "nominal": structure.num_den(structure.theta0),
        "svf_ls": fits.pre["svf_tf"],
        "oe_nls": fits.pre["oe_tf"],
        "raw_oe_nls": fits.raw["oe_tf"],
    }
    if fits.plain is not None:
        out["plain_tf"] = fits.plain["oe_tf"]
    return out


def model_and_fit_datasets(fits: Fits, wins: dict, params: Params) -> dict[str, Dataset]:
    """``model*/...`` of every model and ``fit/<window>/...`` of the final and the raw one."""
    ds = _model_datasets("model", fits.final_tf, "identified plant G(s), u [V] -> sensor [V]")
    ds |= _model_datasets("model_svf", fits.pre["svf_tf"], "SVF equation-error model")
    ds |= _model_datasets("model_raw", fits.raw["oe_tf"], "output-error model on the raw record")
    if fits.plain is not None:
        ds |= _model_datasets("model_plain", fits.plain["oe_tf"], "plain TF, output error")
    tfs = {"raw_full": fits.raw["oe_tf"], "estimation": fits.final_tf, "validation": fits.final_tf}
    return ds | _fit_datasets(tfs, wins, params.initial)


def residual_tests(
    final_tf: tuple[np.ndarray, np.ndarray], wins: dict, params: Params, ds: dict
) -> dict:
    """Residual tests of the final model on both windows (datasets added to ``ds``)."""
    resid = {}
    for name in ("estimation", "validation"):
        w = wins[name]
        e = w.y_win - simulate_window(*final_tf, w, "estimated")
        ra = residual_analysis(e, w.u[w.sl], params.residual_lags)
        resid[name] = {k: v for k, v in ra.items() if np.ndim(v) == 0}
        for key in ("lags", "autocorr", "xlags", "xcorr"):
            ds[f"residuals/{name}/{key}"] = Dataset(ra[key], "", f"{key} of the {name} residuals")
        ds[f"residuals/{name}/e"] = Dataset(e, "V", f"residual y - y_hat ({name}, estimated IC)")
    return resid


def dc_gain(num: np.ndarray, den: np.ndarray) -> float | None:
    """Static gain num(0)/den(0) of a TF (None for a pole at the origin)."""
    return float(num[-1] / den[-1]) if den[-1] != 0 else None


def _pairs(z: np.ndarray) -> np.ndarray:
    z = np.sort_complex(np.asarray(z, complex))
    return np.c_[z.real, z.imag] if z.size else np.zeros((0, 2))


def _model_datasets(prefix: str, tf: tuple, what: str) -> dict[str, Dataset]:
    num, den = (np.asarray(c, float) for c in tf)
    out = {
        f"{prefix}/num": Dataset(num, "", f"{what}: numerator, highest power of s first"),
        f"{prefix}/den": Dataset(den, "", f"{what}: denominator, highest power of s first"),
        f"{prefix}/poles": Dataset(_pairs(np.roots(den)), "rad/s", f"{what}: poles [re, im]"),
        f"{prefix}/zeros": Dataset(_pairs(np.roots(num)), "rad/s", f"{what}: zeros [re, im]"),
    }
    dc = dc_gain(num, den)
    out[f"{prefix}/dc_gain"] = Dataset(
        np.float64(np.nan if dc is None else dc), "V/V", f"{what}: static gain"
    )
    return out


def _fit_datasets(tfs: dict, wins: dict[str, Window], initial: str) -> dict[str, Dataset]:
    ds: dict[str, Dataset] = {}
    for name, (num, den) in tfs.items():
        w = wins[name]
        t = (np.arange(w.sl.start, w.sl.stop)) * w.dt
        ds[f"fit/{name}/t"] = Dataset(t, "s", f"time of the {name} window")
        ds[f"fit/{name}/y"] = Dataset(w.y_win, "V", f"measured sensor voltage ({name})")
        convs = ("zero", "carried", "estimated") if name == "validation" else (initial,)
        for conv in convs:
            which = "raw-record model" if name.startswith("raw") else "final model"
            ds[f"fit/{name}/y_hat_{conv}"] = Dataset(
                simulate_window(num, den, w, conv), "V", f"{which} output ({name}, {conv} IC)"
            )
    return ds
