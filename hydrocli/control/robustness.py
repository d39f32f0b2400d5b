"""Monte Carlo robustness of tuned controllers over plant-parameter spreads.

Each draw scales parameters of the structured model (Eq. 12,
:class:`~hydrocli.plant.linear.LinearModel`); every controller runs the same reference from rest
on that plant (a BP-PID from the same weights, learning online), and its step metrics and, for a
fixed-gain loop, its gain and phase margins are recorded as distributions.

Why 1,000 draws by default: the empirical p-quantile of n draws has a standard error of
``sqrt(p (1 - p) / n)`` in probability, so the reported p95 is a true 93.6-96.4 % quantile (95 %
interval); 64 draws left it anywhere between the 90th and the 100th percentile.

Where the draws come from: ``spreads`` (manufacturing and operating tolerances the
identification cannot see), ``covariance`` (:func:`draw_covariance`, the estimator's own
scatter) or ``auto``, the union of what is known (:func:`union`): the spreads, the covariance
and the model error the identification's audit measured (:func:`model_error_factors`) -- a
covariance alone describes the scatter under the assumed structure, not how far that structure
is from the plant. All factors are drawn before batching, from the stage's seeded generator, so
the result does not depend on the executor or its workers.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import partial
from typing import Any

import numpy as np

from hydrocli.control import TRUNCATE, kernels
from hydrocli.control.design import margins_on_grid_many
from hydrocli.control.design_kernels import step_metrics_rows
from hydrocli.control.pid import PID, discretise_models
from hydrocli.plant.linear import LinearModel

__all__ = [
    "draw_factors",
    "draw_covariance",
    "model_error_factors",
    "union",
    "evaluate_batch",
    "monte_carlo",
    "summarise",
    "verdict",
]

#: Metrics recorded per draw and controller, with units.
METRICS = {
    "settling_time": "s",
    "overshoot": "%",
    "iae": "V*s",
    "settled": "",
    "gain_margin": "dB",
    "phase_margin": "deg",
}
#: The step-metric columns (:data:`hydrocli.control.design_kernels.FIELDS`) of the first
#: four metrics: settling time (2 %), overshoot, IAE, settled.
_COLUMNS = [1, 3, 7, 10]


def draw_factors(settings: Any, rng: np.random.Generator) -> np.ndarray:
    """Multipliers ``1 + z * spread``, ``(draws, len(spreads))`` in the order of
    ``settings.spreads`` (z truncated normal or uniform in [-1, 1])."""
    s = np.array(list(settings.spreads.values()))
    shape = (settings.draws, s.size)
    if settings.distribution == "normal":
        z = np.clip(rng.standard_normal(shape), -TRUNCATE, TRUNCATE)
    else:
        z = rng.uniform(-1.0, 1.0, shape)
    return 1.0 + z * s


def draw_covariance(
    values: np.ndarray,
    cov: np.ndarray,
    draws: int,
    rng: np.random.Generator,
    scale: float = 1.0,
) -> np.ndarray:
    """Multipliers ``theta / theta_hat`` of parameters drawn from N(theta_hat, scale^2 cov),
    ``(draws, parameters)``.

    Truncated at 3 standard deviations (as :func:`draw_factors`), and a draw with a parameter at
    or below zero is drawn again: the physical parameters are positive. Raises ValueError on a
    covariance that is not finite or not positive semi-definite.
    """
    values = np.asarray(values, dtype=float)
    cov = np.asarray(cov, dtype=float) * scale**2
    if not np.all(np.isfinite(cov)):
        raise ValueError("the covariance is not finite (parameters not identifiable)")
    w, V = np.linalg.eigh(0.5 * (cov + cov.T))
    if np.min(w) < -1e-9 * max(1.0, float(np.max(np.abs(w)))):
        raise ValueError("the covariance is not positive semi-definite")
    L = V * np.sqrt(np.clip(w, 0.0, None))
    out = np.empty((draws, values.size))
    todo = np.arange(draws)
    for _ in range(100):
        z = np.clip(rng.standard_normal((todo.size, values.size)), -TRUNCATE, TRUNCATE)
        x = values + z @ L.T
        ok = np.all(x > 0.0, axis=1)
        out[todo[ok]] = x[ok] / values
        todo = todo[~ok]
        if todo.size == 0:
            break
    if todo.size:
        raise ValueError("the covariance keeps drawing non-positive parameters")
    return out


def union(draws: int, parts: Sequence[tuple[Sequence[str], np.ndarray]]) -> tuple[list, Any]:
    """Multipliers of independent sources combined: the union of their parameters, the product
    of their factors where two sources scale the same parameter."""
    names = list(dict.fromkeys(n for ns, _ in parts for n in ns))
    out = np.ones((draws, len(names)))
    for ns, f in parts:
        for j, n in enumerate(ns):
            out[:, names.index(n)] *= f[:, j]
    return names, out


def model_error_factors(
    audit: Mapping[str, Any], draws: int, rng: np.random.Generator, unvalidated: float
) -> tuple[list[str], np.ndarray, dict[str, str]]:
    """Multipliers ``(names, factors, sources)`` that cover the model error the identification's
    audit measured.

    * Magnitude error over the validated band (RMS, dB): the loop gain ``K_q`` (which scales
      only the gain) is log-normal with that standard deviation.
    * Static-gain error (``dc_gain.ratio`` = model / reference): ``K_ce`` and ``omega_r`` are
      scaled together by ``ratio^u``, ``u`` uniform in [0, 1], so the static gain spans the
      model's to the reference's while the gain above ``omega_r`` (``~ omega_r / K_ce``), where
      the loop crosses over, stays.
    * The unvalidated band: when the loop's gain crossover lies above the validated band,
      ``omega_h``, ``xi_h`` and ``tau_v`` get the relative spread ``unvalidated`` (truncated
      normal): the margins are then set where no data checked the model.
    """
    names: list[str] = []
    cols: list[np.ndarray] = []
    why: dict[str, str] = {}
    rms = (audit.get("errors") or {}).get("rms_magnitude_error_db")
    if isinstance(rms, int | float) and rms > 0:
        sigma = float(rms) * np.log(10.0) / 20.0
        z = np.clip(rng.standard_normal(draws), -TRUNCATE, TRUNCATE)
        names.append("K_q")
        cols.append(np.exp(sigma * z))
        why["K_q"] = f"loop gain: log-normal, {rms:.3g} dB RMS magnitude error in the band"
    ratio = (audit.get("dc_gain") or {}).get("ratio")
    if isinstance(ratio, int | float) and ratio > 0 and abs(np.log(ratio)) > 1e-3:
        m = float(ratio) ** rng.uniform(0.0, 1.0, draws)
        for n in ("K_ce", "omega_r"):
            names.append(n)
            cols.append(m)
            why[n] = f"static gain: x1 to x{1 / ratio:.3g} (the audit's model/reference)"
    band_high = (audit.get("band") or {}).get("high")
    crossover = (audit.get("crossover") or {}).get("model")
    if (
        unvalidated > 0
        and isinstance(band_high, int | float)
        and isinstance(crossover, int | float)
        and crossover > band_high
    ):
        for n in ("omega_h", "xi_h", "tau_v"):
            z = np.clip(rng.standard_normal(draws), -TRUNCATE, TRUNCATE)
            names.append(n)
            cols.append(np.clip(1.0 + unvalidated * z, 1e-3, None))
            why[n] = (
                f"unvalidated band: +/-{unvalidated:.0%} (crossover {crossover:.4g} rad/s "
                f"above the validated {band_high:.4g} rad/s)"
            )
    f = np.column_stack(cols) if cols else np.ones((draws, 0))
    return names, f, why


def evaluate_batch(
    centre: Mapping[str, float],
    names: Sequence[str],
    controllers: Mapping[str, Any],
    r: np.ndarray,
    sample_time: float,
    factors: np.ndarray,
) -> np.ndarray:
    """Metrics ``(rows, controllers, len(METRICS))`` of every controller on the plant of every
    row of ``factors``.

    Module-level so executors can ship it to worker processes. Settling time is the 2 % one (NaN
    if never settled); margins are NaN for a BP-PID and for an unstable loop.
    """
    base = LinearModel(**centre)
    t = np.arange(r.size) * sample_time
    out = np.full((len(factors), len(controllers), len(METRICS)), np.nan)
    plants = discretise_models(
        [
            base.with_(**{n: centre[n] * float(f) for n, f in zip(names, row, strict=True)})
            for row in factors
        ],
        sample_time,
    )
    fixed = {j: c for j, c in enumerate(controllers.values()) if type(c) is PID}
    if fixed and plants:  # the plants' frequency responses once for every fixed-gain PID
        for j, margins in zip(
            fixed, margins_on_grid_many(plants, list(fixed.values())), strict=True
        ):
            out[:, j, 4:6] = margins
    for j, ctrl in enumerate(controllers.values()):
        c = ctrl.copy() if hasattr(ctrl, "copy") else ctrl  # same start every draw
        c.reset()
        sim = kernels.simulate_batch(plants, c, r)
        finite = np.all(np.isfinite(sim["y"]), axis=1)
        m = step_metrics_rows(t, sim["y"], r, sim["u"])  # step_metrics per row, compiled
        out[finite, j, :4] = m[finite][:, _COLUMNS]
        out[~finite, j, 3] = 0.0
    return out


def monte_carlo(
    centre: Mapping[str, float],
    controllers: Mapping[str, Any],
    r: np.ndarray,
    sample_time: float,
    settings: Any,
    rng: np.random.Generator,
    executor: Any,
    progress: Any = None,
    drawn: tuple[Sequence[str], np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Draw the plants (or take ``drawn``) and evaluate every controller on them:
    ``(factors, values)``."""
    names, factors = drawn if drawn is not None else (settings.spreads, draw_factors(settings, rng))
    fn = partial(
        evaluate_batch,
        dict(centre),
        tuple(names),
        dict(controllers),
        np.ascontiguousarray(r, dtype=float),
        float(sample_time),
    )
    parts = executor.map_batches(fn, factors, progress=progress)
    return factors, np.concatenate(parts)


def _stats(x: np.ndarray) -> dict[str, float | None]:

    ok = x[np.isfinite(x)]
    if ok.size == 0:
        return {k: None for k in ("mean", "median", "p05", "p95", "min", "max")}
    q = np.percentile(ok, [5, 50, 95])
    return {
        "mean": float(ok.mean()),
        "median": float(q[1]),
        "p05": float(q[0]),
        "p95": float(q[2]),
        "min": float(ok.min()),
        "max": float(ok.max()),
    }


def summarise(names: Sequence[str], values: np.ndarray) -> dict[str, dict[str, Any]]:
    """Per controller: the distribution of each metric (``None`` where undefined), the settled
    fraction and the number of diverged draws."""
    keys = list(METRICS)
    out: dict[str, dict[str, Any]] = {}
    for j, name in enumerate(names):
        v = values[:, j]
        settled = v[:, keys.index("settled")]
        out[name] = {k: _stats(v[:, keys.index(k)]) for k in keys[: v.shape[1]] if k != "settled"}
        out[name]["settled_fraction"] = float(np.mean(settled == 1.0))
        out[name]["diverged"] = int(np.sum(np.isnan(v[:, keys.index("iae")])))
    return out


def verdict(summary: Mapping[str, Mapping[str, Any]]) -> str:
    """One sentence comparing the controllers' median and 95th-percentile settling times."""
    parts = []
    for name, s in summary.items():
        st = s["settling_time"]
        if st["median"] is None:
            parts.append(f"{name}: never settled")
            continue
        parts.append(
            f"{name}: median {st['median']:.3g} s, p95 {st['p95']:.3g} s, "
            f"settled in {100 * s['settled_fraction']:.0f} % of draws"
        )
    return "; ".join(parts)
