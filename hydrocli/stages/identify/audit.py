"""The identify stage's audit: the identified model against the truth where it is known.

A simulated record was made by the nonlinear simulator, so its linearisation at the record's
operating point (:func:`hydrocli.plant.linear.linearise`, at the mean recorded force and the
supply pressure the simulator settled at) is the truth the model should match over the band
the data support.  An imported record has no truth: the same Bode plot shows an empirical
transfer-function estimate from the data instead (it is shown for simulated runs too).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

from hydrocli.control.pid import PID
from hydrocli.ident import RECORD_FACTOR
from hydrocli.ident import audit as ia
from hydrocli.ident.design import gain_crossover
from hydrocli.ident.model import Structured
from hydrocli.ident.preprocess import Prepared
from hydrocli.plant.linear import linearise
from hydrocli.plant.nonlinear import settled_supply_pressure
from hydrocli.stages.base import Dataset, StageContext
from hydrocli.stages.identify.estimation import Fits
from hydrocli.stages.identify.validation import dc_gain
from hydrocli.stages.physics import plant_params

__all__ = ["Audit", "audit"]

#: Parameter draws for the model's confidence band.
DRAWS = 200


@dataclass
class Audit:
    """What the audit found: JSON-able ``results`` and the ``audit/...`` Bode curves as
    ``datasets``."""

    results: dict = field(default_factory=dict)
    datasets: dict = field(default_factory=dict)


def _truth(dg: Any, ctx: StageContext, y_volts: np.ndarray) -> dict | None:
    """The simulator's linearisation at the record's operating point (simulated runs only)."""
    r = getattr(dg, "results", {}) or {}
    if r.get("source") != "simulated":
        return None
    plant = plant_params(ctx.bench, ctx.inputs)
    p_s = float(settled_supply_pressure(plant, r.get("supply_pressure", plant.p_relief)))
    force = y_volts / plant.K_fF
    op, lo, hi = float(np.mean(force)), *np.percentile(force, [5.0, 95.0])

    def lin(F: float) -> control.StateSpace:
        return linearise(plant, p_s, F / plant.A_p)

    ss = lin(op)
    poles = np.linalg.eigvals(np.asarray(ss.A, float))
    return {
        "ss": ss,
        "operating_point": {
            "force": op,
            "load_pressure": op / plant.A_p,
            "supply_pressure": p_s,
        },
        "dc_gain": float(np.real(control.dcgain(ss))),
        "dc_gain_range": sorted(float(np.real(control.dcgain(lin(F)))) for F in (lo, hi)),
        "force_range": [float(lo), float(hi)],
        "poles": poles,
        "slowest_time_constant": float(1.0 / np.min(np.abs(poles.real))),
    }


def _pole_list(z: np.ndarray) -> list[list[float]]:
    """Poles as [re, im] pairs [rad/s], slowest first."""
    z = np.asarray(z, complex)
    z = z[np.argsort(np.abs(z))]
    return [[float(v.real), float(v.imag)] for v in z]


def audit(
    fits: Fits,
    structure: Structured,
    prep: Prepared,
    dg: Any,
    ctx: StageContext,
    min_coherence: float = 0.8,
) -> Audit:
    """Compare the identified model with the truth (simulated) or the data (always).

    The validated band spans where the data are coherent (coherence >= ``min_coherence``),
    within the estimation window's lowest frequency, the excitation's edge and Nyquist.
    ``results``: ``band`` [rad/s] and the ``coherence`` behind it, ``dc_gain``, ``errors`` over
    the band (dB, deg), ``poles`` [rad/s], the study loop's ``crossover`` [rad/s] on the model
    (and on the linearisation) and the record's length against the one that would see the
    slowest pole; ``datasets``: the Bode curves.
    """
    num, den = fits.final_tf
    est_window = (prep.estimation.stop - prep.estimation.start) * prep.dt
    edge = ((getattr(dg, "results", {}) or {}).get("excitation_band") or {}).get("high")
    emp = _empirical(dg, prep.dt, ctx.bench.sensor.gain)
    span = ia.coherent_range(emp.omega, emp.coherence, min_coherence)
    coherent = (0.0, 0.0) if span is None else span
    band = ia.valid_band(est_window, prep.dt, edge, coherent, min_coherence)
    truth = _truth(dg, ctx, np.asarray(dg["y"], float) * ctx.bench.sensor.gain)
    lo = min(band.low, 2.0 * np.pi / est_window)
    lo = min(lo, 1.0 / truth["slowest_time_constant"]) / 3 if truth else lo / 3
    pid = PID.from_settings(ctx.controller)
    wc = gain_crossover(num, den, pid)
    w = ia.frequency_grid(lo, max(np.pi / prep.dt, 1.5 * (wc or 0.0)), 300)
    H = ia.response(num, den, w)
    cb = ia.confidence_band(structure, fits.pre["oe"], w, ctx.rng("audit"), DRAWS)
    ds = _bode_datasets(w, H, cb, emp)
    out: dict[str, Any] = {
        "truth": "none: imported record (the Bode plot shows the empirical estimate)",
        "band": band.as_dict(),
        "coherence": {
            "level": min_coherence,
            "low": None if span is None else span[0],
            "top": None if span is None else span[1],
            "of": emp.method.split(" (")[0],
        },
        "empirical": emp.method,
        "dc_gain": {"model": dc_gain(num, den)},
        "poles": {"model": _pole_list(np.roots(den))},
        "crossover": {"model": wc, "controller": "the study's PID"},
        "confidence_band": f"95 % of {DRAWS} parameter draws from the covariance"
        if cb
        else "none: the covariance is not finite",
        "record": {
            "estimation_window": est_window,
            "duration": float(len(dg["t"]) * (dg["t"][1] - dg["t"][0])),
        },
    }
    if truth is not None:
        _against_truth(out, ds, truth, H, w, band, pid)
    return Audit(out, ds)


def _bode_datasets(w: np.ndarray, H: np.ndarray, cb: dict | None, emp: ia.EmpiricalTF) -> dict:
    """``audit/...``: the model's Bode curves with its band, and the empirical estimate."""
    ds = {
        "audit/omega": Dataset(w, "rad/s", "frequencies of the audit's Bode curves"),
        "audit/model/magnitude": Dataset(ia.magnitude_db(H), "dB", "identified model |G|"),
        "audit/model/phase": Dataset(ia.phase_deg(H), "deg", "identified model phase"),
    }
    for k, v in (cb or {}).items():
        unit = "dB" if k.startswith("magnitude") else "deg"
        ds[f"audit/model/{k}"] = Dataset(v, unit, f"identified model, 95 % band: {k}")
    return ds | {
        "audit/data/omega": Dataset(emp.omega, "rad/s", "frequencies of the empirical estimate"),
        "audit/data/magnitude": Dataset(ia.magnitude_db(emp.H), "dB", "empirical |G| (Welch)"),
        "audit/data/phase": Dataset(
            np.degrees(np.angle(emp.H)), "deg", "empirical phase (wrapped)"
        ),
        "audit/data/coherence": Dataset(emp.coherence, "", "coherence of the estimate"),
    }


def _against_truth(out, ds, truth, Hm, w, band, pid) -> None:
    """Add the linearisation's Bode curves, and the model's errors against it, to the audit."""
    ss = truth["ss"]
    A, B, C, D = (np.asarray(m, float) for m in (ss.A, ss.B, ss.C, ss.D))
    Ht = ia.ss_response(A, B, C, D, w)
    ds["audit/linearisation/magnitude"] = Dataset(
        ia.magnitude_db(Ht), "dB", "simulator's linearisation |G| at the operating point"
    )
    ds["audit/linearisation/phase"] = Dataset(
        ia.phase_deg(Ht), "deg", "simulator's linearisation phase at the operating point"
    )
    inside = (w >= band.low) & (w <= band.high)
    model_dc = out["dc_gain"]["model"]
    out["truth"] = "linearisation of the nonlinear simulator at the record's operating point"
    out["operating_point"] = truth["operating_point"]
    out["dc_gain"].update(
        linearisation=truth["dc_gain"],
        ratio=(model_dc / truth["dc_gain"]) if model_dc is not None else None,
        linearisation_range=truth["dc_gain_range"],
        force_range=truth["force_range"],
    )
    out["errors"] = ia.compare(Hm[inside], Ht[inside]) if inside.any() else {}
    out["poles"]["linearisation"] = _pole_list(truth["poles"])
    tf = control.ss2tf(ss)
    num_t, den_t = np.ravel(tf.num[0][0]), np.ravel(tf.den[0][0])
    out["crossover"]["linearisation"] = gain_crossover(num_t, den_t, pid)
    tau = truth["slowest_time_constant"]
    out["record"].update(
        slowest_time_constant=tau,
        record_needed=RECORD_FACTOR * tau,
        record_factor=RECORD_FACTOR,
    )


def _empirical(dg: Any, dt: float, K_fF: float) -> ia.EmpiricalTF:
    u = np.asarray(dg["u"], float)
    y = np.asarray(dg["y"], float) * K_fF
    step = max(1, int(round(dt / float(dg["t"][1] - dg["t"][0]))))
    cmd = np.asarray(dg["command"], float) * K_fF if "command" in getattr(dg, "data", {}) else None
    emp = ia.empirical_tf(u[::step], y[::step], dt, None if cmd is None else cmd[::step])
    # the sampled record lags the continuous model by the hold's half sample: remove it
    H = emp.H * np.exp(0.5j * emp.omega * dt)
    return ia.EmpiricalTF(
        emp.omega, H, emp.coherence, emp.method + ", half-sample hold delay removed"
    )
