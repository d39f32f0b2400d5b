"""A PID designed to stated stability margins on a linear model: the study's controller when
the manifest gives none.

The rule: among the PIDs of Eq. 19 whose sampled loop ``C(z) G_zoh(z)`` is stable with at least
the stated phase and gain margins, whose gain at the Nyquist frequency ``|C(z = -1)|`` (what
sensor noise near Nyquist sees) stays within a noise limit, and whose first-sample response to
the design step, ``(kp + kd) r``, stays within the valve's command limit (so the linear design
holds on a full-range step), take the one of least ITAE on that step
(:func:`hydrocli.control.design.step_cost`, overshoot beyond 5 % penalised).  The margins are
constraints, the step response the objective -- the usual form of a robustly constrained PID
design (Astrom & Hagglund's MIGO maximises the integral gain instead; on these force servos
that alone gave closed-loop damping ratios of 0.08).  The gains are searched on a log grid
below the largest proportional gain the limits allow, then on a finer grid around the best
point; the margins of the answer are those of :func:`hydrocli.control.design.loop_margins`
(python-control), not the grid's.

:func:`check_margins` judges a given PID on the same loop against acceptance margins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hydrocli.control.design import (
    closed_loop_poles,
    hf_gain,
    loop_margins,
    margins_on_grid_many,
    step_cost,
    worst_damping,
)
from hydrocli.control.pid import PID, discretise_plant

__all__ = ["MarginTargets", "NoDesign", "design_pid", "check_margins", "margin_summary"]

#: Decades searched below the largest proportional gain the limits allow, ``kp_max``
#: (``min(noise_gain_max, command_limit / step)``), and below ``kp_max`` for the integral gain.
KP_DECADES = 6.0
KI_DECADES = 8.0
#: Derivative gains searched, as fractions of ``noise_gain_max / 2`` (0 first: a PI).
KD_FRACTIONS = (0.0, 0.02, 0.1, 0.3)
COARSE = 30
FINE = 9
#: The design step: its length [s] and the overshoot [%] beyond which its cost rises.
DURATION = 0.5
OVERSHOOT_MAX = 5.0


@dataclass(frozen=True)
class MarginTargets:
    """What a designed PID must meet."""

    phase_margin: float  # least phase margin [deg]
    gain_margin: float  # least gain margin, how far the loop gain may rise [dB]
    noise_gain_max: float  # largest |C(z = -1)| [V/V]
    command_limit: float  # the valve's effective command limit [V]
    step: float  # the design step [sensor V]: (kp + kd) step <= command_limit


class NoDesign(ValueError):
    """No PID on the search grid meets the targets (the message says which bound binds)."""


def _candidates(kp: np.ndarray, ki: np.ndarray, kd: np.ndarray) -> np.ndarray:
    return np.stack(np.meshgrid(kp, ki, kd, indexing="ij"), axis=-1).reshape(-1, 3)


def _feasible(
    plant: tuple, gains: np.ndarray, ts: float, t: MarginTargets, tf: float
) -> tuple[np.ndarray, np.ndarray]:
    """Which gain rows meet every target on the grid, and their grid margins (gm, pm)."""
    pids = [PID(kp, ki, kd, ts, t.command_limit, tf) for kp, ki, kd in gains]
    m = np.array([r[0] for r in margins_on_grid_many([plant], pids)])  # (pids, 2)
    hf = np.array([hf_gain(p) for p in pids])
    kick = (gains[:, 0] + gains[:, 2]) * abs(t.step)
    ok = ~np.isnan(m[:, 0])  # NaN: an unstable closed loop
    ok &= m[:, 0] >= t.gain_margin
    ok &= m[:, 1] >= t.phase_margin
    ok &= hf <= t.noise_gain_max
    ok &= kick <= t.command_limit
    return ok, m


def design_pid(
    model: Any,
    sample_time: float,
    targets: MarginTargets,
    derivative_filter: float = 0.0,
    duration: float = DURATION,
) -> tuple[PID, dict[str, Any]]:
    """The PID of least step cost among those that meet ``targets`` on ``model`` (output limit:
    the command limit), and a JSON-able account of the design.

    Raises :class:`NoDesign` when no searched PID meets every target.
    """
    ts, t = float(sample_time), targets
    plant = discretise_plant(model, ts)
    kp_max = min(t.noise_gain_max, t.command_limit / max(abs(t.step), 1e-12))
    kd = np.array(KD_FRACTIONS) * t.noise_gain_max / 2.0
    kp = kp_max * np.geomspace(10.0**-KP_DECADES, 1.0, COARSE)
    ki = kp_max * np.geomspace(10.0**-KI_DECADES, 1.0, COARSE)
    gains = _candidates(kp, ki, kd)
    ok, _ = _feasible(plant, gains, ts, t, derivative_filter)
    if not ok.any():
        raise NoDesign(_why_none(plant, gains, ts, t, derivative_filter))
    cost = _costs(plant, gains[ok], ts, t, derivative_filter, duration)
    best = gains[ok][int(np.argmin(cost))]
    sp, si = 10.0 ** (KP_DECADES / (COARSE - 1)), 10.0 ** (KI_DECADES / (COARSE - 1))
    fine = _candidates(
        best[0] * np.geomspace(1 / sp, sp, FINE),
        best[1] * np.geomspace(1 / si, si, FINE),
        np.unique(np.concatenate([[best[2]], best[2] * np.array([0.7, 1.4])])),
    )
    ok_f, _ = _feasible(plant, fine, ts, t, derivative_filter)
    pool = np.concatenate([fine[ok_f], best[None]])
    pool_cost = _costs(plant, pool, ts, t, derivative_filter, duration)
    for k in np.argsort(pool_cost, kind="stable")[:25]:
        g = pool[k]
        pid = PID(float(g[0]), float(g[1]), float(g[2]), ts, t.command_limit, derivative_filter)
        m = loop_margins(model, pid)
        if _meets(m, t):
            return pid, _info(model, pid, m, t, float(pool_cost[k]), duration)
    raise NoDesign(_why_none(plant, gains, ts, t, derivative_filter))


def _costs(
    plant: tuple, gains: np.ndarray, ts: float, t: MarginTargets, tf: float, duration: float
) -> np.ndarray:
    """:func:`~hydrocli.control.design.step_cost` of each gain row on the design step."""
    return np.array(
        [
            step_cost(
                plant,
                PID(kp, ki, kd, ts, t.command_limit, tf),
                duration=duration,
                amplitude=t.step,
                overshoot_max=OVERSHOOT_MAX,
            )
            for kp, ki, kd in gains
        ]
    )


def _meets(m: dict[str, Any], t: MarginTargets) -> bool:
    gm = math.inf if m["gain_margin_db"] is None else m["gain_margin_db"]
    pm = math.inf if m["phase_margin_deg"] is None else m["phase_margin_deg"]
    return bool(m["stable"]) and gm >= t.gain_margin - 1e-6 and pm >= t.phase_margin - 1e-6


def _info(
    model: Any, pid: PID, m: dict, t: MarginTargets, cost: float, duration: float
) -> dict[str, Any]:
    kp, ki, kd = pid.gains
    return {
        "method": f"least ITAE of a {duration:g} s step of the reference force (overshoot "
        f"beyond {OVERSHOOT_MAX:g} % penalised) among the PIDs whose sampled loop on the "
        "bench's linearisation keeps the stated margins, noise and command limits (log grid "
        "search, then a finer grid around the best)",
        "targets": {
            "phase_margin_deg": t.phase_margin,
            "gain_margin_db": t.gain_margin,
            "noise_gain_max": t.noise_gain_max,
            "command_limit": t.command_limit,
            "design_step": t.step,
        },
        "margins": m,
        "noise_gain": hf_gain(pid),
        "kick": (kp + kd) * abs(t.step),
        "damping": worst_damping(closed_loop_poles(model, pid), pid.sample_time),
        "step_cost": cost,
    }


def _why_none(plant: tuple, gains: np.ndarray, ts: float, t: MarginTargets, tf: float) -> str:
    """Which target no stable candidate meets, in words."""
    pids = [PID(kp, ki, kd, ts, t.command_limit, tf) for kp, ki, kd in gains]
    m = np.array([r[0] for r in margins_on_grid_many([plant], pids)])
    stable = ~np.isnan(m[:, 0])
    if not stable.any():
        return "no searched PID gives a stable sampled loop"
    best_pm = float(np.nanmax(np.where(m[:, 0] >= t.gain_margin, m[:, 1], -np.inf)))
    return (
        f"no searched PID meets phase margin >= {t.phase_margin:g} deg and gain margin >= "
        f"{t.gain_margin:g} dB within |C(-1)| <= {t.noise_gain_max:g} V/V and a first-sample "
        f"command <= {t.command_limit:.3g} V (best phase margin at that gain margin: "
        f"{best_pm:.3g} deg)"
    )


def check_margins(
    model: Any, pid: PID, phase_margin: float, gain_margin: float
) -> tuple[bool, dict[str, Any]]:
    """A given PID's margins on ``model`` and whether they meet the acceptance margins [deg,
    dB].

    The margins are :func:`~hydrocli.control.design.loop_margins` plus ``spectral_radius``
    (largest closed-loop pole magnitude) and ``damping`` (least damping ratio of its poles).
    """
    m = loop_margins(model, pid)
    z = closed_loop_poles(model, pid)
    m = {
        **m,
        "spectral_radius": float(np.max(np.abs(z))),
        "damping": worst_damping(z, pid.sample_time),
    }
    return _meets(m, MarginTargets(phase_margin, gain_margin, math.inf, math.inf, 0.0)), m


def margin_summary(m: dict[str, Any]) -> str:
    """Margins in one phrase: ``phase margin 52 deg at 120 rad/s, gain margin 9.1 dB``."""
    if not m.get("stable", True):
        return f"unstable (largest closed-loop pole |z| = {m.get('spectral_radius', math.nan):.3g})"
    pm, gm = m.get("phase_margin_deg"), m.get("gain_margin_db")
    wc = m.get("gain_crossover")
    p = "no gain crossover" if pm is None else f"phase margin {pm:.3g} deg"
    if pm is not None and wc is not None:
        p += f" at {wc:.4g} rad/s"
    g = "gain margin infinite" if gm is None else f"gain margin {gm:.3g} dB"
    return f"{p}, {g}"
