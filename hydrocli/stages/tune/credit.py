"""Honest credit for the BP-PID: what its online learning adds, apart from its initial gains.

A BP-PID's first gains come from its random initial weights, so a BP-PID that beats the
manifest's PID may do so only because those random gains happen to be better.  Three
references separate the two effects (issue 14, item 4):

``pid``
    the manifest's fixed PID;
``initial_gains``
    a fixed PID at the network's initial gains (what the random weights give at rest);
``frozen``
    the same network with learning off (its gains still follow its inputs).

Each of ``bppid.credit_seeds`` networks (seed 0 is the tuned one) runs every scenario as
itself, frozen, and as the fixed PID at its initial gains; the paired differences (learning
minus reference) over the seeds are the learning effect, reported with their spread.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hydrocli.control.bppid import BPPID
from hydrocli.control.metrics import step_metrics
from hydrocli.control.pid import PID
from hydrocli.stages.base import Dataset, StageContext
from hydrocli.stages.tune.params import Params
from hydrocli.stages.tune.steps import make_bppid, run_scenarios

__all__ = ["VARIANTS", "bppid_credit", "headline"]

#: The BP-PID and its two references, per seed.
VARIANTS = ("learning", "frozen", "initial_gains")
_METRICS = ("settling_time_2", "overshoot", "iae")


def _networks(params: Params, ctx: StageContext, tuned: BPPID, ts: float, plant: tuple) -> list:
    nets = [tuned]
    for i in range(1, params.bppid.credit_seeds):
        nets.append(make_bppid(params, ctx, ts, plant, ctx.rng("bppid", "credit", i)))
    return nets


def _variants(net: BPPID) -> dict[str, Any]:

    frozen = net.copy()
    frozen.learning = False
    fixed = PID(*net.gains, net.sample_time, net.output_limit, net.derivative_filter, net.delay)
    return {"learning": net.copy(), "frozen": frozen, "initial_gains": fixed}


def _metrics(sim: dict) -> tuple[float, float, float]:

    m = step_metrics(sim["t"], sim["y"], r=sim["r"], u=sim["u"])
    return m.settling_time_2, m.overshoot, _iae(sim)


def _iae(sim: dict) -> float:
    """The whole run's IAE, integral |r - y| dt [V s] (trapezoidal)."""

    return float(np.trapezoid(np.abs(sim["r"] - sim["y"]), sim["t"]))


def _stats(x: np.ndarray) -> dict[str, float | None]:

    ok = x[np.isfinite(x)]
    if ok.size == 0:
        return {"mean": None, "std": None, "min": None, "max": None, "n": 0}
    return {
        "mean": float(ok.mean()),
        "std": float(ok.std(ddof=1)) if ok.size > 1 else 0.0,
        "min": float(ok.min()),
        "max": float(ok.max()),
        "n": int(ok.size),
    }


def bppid_credit(
    params: Params,
    ctx: StageContext,
    ctrls: dict[str, Any],
    plant: tuple,
    inputs: list[tuple],
    ts: float,
    metrics: dict[str, Any],
) -> tuple[dict[str, Dataset], dict[str, Any]]:
    """The learning effect of the BP-PID against a fixed PID at its initial gains and frozen:
    ``credit/...`` datasets and the results (statistics over seeds, paired effects, seed 0's
    values, headline).

    The step metrics are those of the first scenario's step (the headline scenario; a plant
    change later in the run is not part of it); the IAE is the whole run's, per scenario.
    """
    names = [sc.name for sc in params.scenarios]
    nets = _networks(params, ctx, ctrls["bppid"], ts, plant)
    step = {v: np.full((len(nets), len(_METRICS)), np.nan) for v in VARIANTS}
    iae = {v: np.full((len(nets), len(names)), np.nan) for v in VARIANTS}
    gains = np.array([net.gains for net in nets])
    seed0: dict[str, np.ndarray] = {}
    for i, net in enumerate(nets):
        for v, c in _variants(net).items():
            sims, _ = run_scenarios(plant, c, inputs, ts)
            k = _step_end(params, ts, sims[0]["t"].size)
            first = {key: a[:k] if key != "gains" else a for key, a in sims[0].items()}
            step[v][i] = _metrics(first)
            iae[v][i] = [_iae(s) for s in sims]
            if i == 0:
                seed0[v] = sims[0]["y"]
    ds = {"credit/network_gains": Dataset(gains, "", "per seed: the network's initial gains")}
    for v in VARIANTS:
        ds[f"credit/seed0/{v}/y"] = Dataset(seed0[v], "V", f"{v}, seed 0, {names[0]}: output")
        for j, m in enumerate(_METRICS):
            unit = {"settling_time_2": "s", "overshoot": "%", "iae": "V*s"}[m]
            ds[f"credit/{v}/{m}"] = Dataset(step[v][:, j], unit, f"{v}, {names[0]}, per seed")
        ds[f"credit/{v}/iae_per_scenario"] = Dataset(
            iae[v], "V*s", f"{v}: whole-run IAE per seed and scenario ({', '.join(names)})"
        )
    res = _summarise(names, step, iae, gains)
    pid = metrics[names[0]].get("pid", {}).get("step") if "pid" in ctrls else None
    res["pid"] = {m: pid[m] for m in _METRICS} if pid else None
    res["headline"] = headline(res)
    return ds, res


def _step_end(params: Params, ts: float, n: int) -> int:
    sc = params.scenarios[0]
    return n if sc.change_at is None else int(round(sc.change_at / ts))


def _summarise(names: list[str], step: dict, iae: dict, gains: np.ndarray) -> dict[str, Any]:

    learn = step["learning"]
    out: dict[str, Any] = {
        "seeds": int(gains.shape[0]),
        "scenario": names[0],
        "seed0": {v: dict(zip(_METRICS, map(float, step[v][0]), strict=True)) for v in VARIANTS},
        "initial_gains_seed0": gains[0].tolist(),
        "variants": {
            v: {m: _stats(step[v][:, j]) for j, m in enumerate(_METRICS)} for v in VARIANTS
        },
        "learning_effect": {},
    }
    for ref in ("initial_gains", "frozen"):
        other = step[ref]
        with np.errstate(invalid="ignore", divide="ignore"):
            iae_pct = 100.0 * (iae["learning"] / iae[ref] - 1.0)
        out["learning_effect"][f"vs_{ref}"] = {
            "settling_time_2": _stats(learn[:, 0] - other[:, 0]),
            "overshoot_points": _stats(learn[:, 1] - other[:, 1]),
            "iae_percent": _stats(iae_pct[:, 0]),
            "iae_percent_per_scenario": {sc: _stats(iae_pct[:, j]) for j, sc in enumerate(names)},
            "iae_lower_fraction": float(np.mean(iae["learning"] < iae[ref])),
        }
    return out


def _pm(s: dict[str, Any], spec: str = ".3g") -> str:
    if s["mean"] is None:
        return "undefined"
    return (
        f"{s['mean']:{spec}} +/- {s['std']:{spec}} (range {s['min']:{spec}} to {s['max']:{spec}})"
    )


def headline(res: dict[str, Any]) -> str:
    """One sentence: where the BP-PID's advantage comes from (initial gains vs learning)."""
    s0, g = res["seed0"], res["initial_gains_seed0"]
    t = lambda v: _t(s0[v]["settling_time_2"])  # noqa: E731
    parts = []
    if res["pid"] is not None:
        parts.append(
            f"BP-PID settles in {t('learning')} ({s0['learning']['overshoot']:.3g} % overshoot) "
            f"against the manifest PID's {_t(res['pid']['settling_time_2'])} "
            f"({res['pid']['overshoot']:.3g} %)"
        )
    else:
        parts.append(f"BP-PID settles in {t('learning')}")
    parts.append(
        f"a fixed PID at the network's initial gains ({g[0]:.3g} / {g[1]:.3g} / {g[2]:.3g}) "
        f"settles in {t('initial_gains')} ({s0['initial_gains']['overshoot']:.3g} %), the "
        f"frozen network in {t('frozen')} ({s0['frozen']['overshoot']:.3g} %)"
    )
    eff = res["learning_effect"]["vs_initial_gains"]
    fro = res["learning_effect"]["vs_frozen"]
    parts.append(
        f"over {res['seeds']} seeded networks ({res['scenario']}), online learning changes the "
        f"overshoot by {_pm(eff['overshoot_points'])} points, the settling time by "
        f"{_pm(eff['settling_time_2'])} s and the IAE by {_pm(eff['iae_percent'])} % against "
        f"the fixed PID at the initial gains, and the IAE by {_pm(fro['iae_percent'])} % "
        "against the frozen network"
    )
    return "; ".join(parts) + "."


def _t(v: float | None) -> str:
    return "never (not settled)" if v is None or not math.isfinite(v) else f"{v:.3g} s"
