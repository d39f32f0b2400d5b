"""Identification experiment design from the plant: record length, sample time, excitation hold
and levels, each from a rule on the bench's linearisation (the rules and their reasons:
docs/identification.md).  Pure functions on floats (the caller linearises the plant).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import control
import numpy as np

from hydrocli.control.design import loop_tf
from hydrocli.control.pid import PID
from hydrocli.ident import MIN_RECORD_SAMPLES, NYQUIST_FACTOR, RECORD_FACTOR, RESONANCE_FACTOR

__all__ = [
    "RECORD_FACTOR",
    "NYQUIST_FACTOR",
    "RESONANCE_FACTOR",
    "MIN_RECORD_SAMPLES",
    "BAND_FACTOR",
    "HOLD_RULE",
    "FORCE_FRACTION",
    "SMALL_SIGNAL_FRACTION",
    "PlantFacts",
    "small_signal_command",
    "Design",
    "gain_crossover",
    "plant_facts",
    "design",
    "hold_band_edge",
]

#: Excitation band edge over the loop crossover.
BAND_FACTOR = 2.0
#: ``omega h`` at the -3 dB edge of a random step sequence of hold ``h``.
HOLD_RULE = 2.78
#: Fraction of the sensor range the excitation moves the force over.
FORCE_FRACTION = 0.2
#: Largest opening's orifice pressure-flow coefficient over the null leakage coefficient: over
#: uniform levels in [-a, a] the mean opening is a / 2, so the effective K_ce (and the static
#: gain) stays within 1 + SMALL_SIGNAL_FRACTION / 2 = 1.25x of the linearisation's.
SMALL_SIGNAL_FRACTION = 0.5


@dataclass(frozen=True)
class PlantFacts:
    """What the design needs from the bench's linearisation at the operating point.

    Parameters
    ----------
    slowest_time_constant : float
        ``1 / min |Re p|`` over the linearisation's poles [s].
    crossover : float or None
        Loop gain crossover of the manifest's controller on the linearisation [rad/s].
    dc_gain : float
        Static gain, valve command [V] -> sensor [V].
    poles : numpy.ndarray
        The linearisation's poles [rad/s].
    small_signal : float or None, optional
        Largest valve command [V] around the operating point for which the linearisation
        holds (:func:`small_signal_command`); None: not known (no bound).
    """

    slowest_time_constant: float
    crossover: float | None
    dc_gain: float
    poles: np.ndarray
    small_signal: float | None = None

    @property
    def resonance(self) -> float | None:
        """The hydraulic resonance: the largest |p| of a complex pole pair [rad/s] (or None)."""
        p = np.asarray(self.poles, complex)
        pairs = p[np.abs(p.imag) > 1e-6 * np.abs(p)]
        return float(np.max(np.abs(pairs))) if pairs.size else None


@dataclass(frozen=True)
class Design:
    """A derived identification experiment.

    Parameters
    ----------
    duration, sample_time, hold : float
        Record length, recording sample time and excitation hold [s].
    low, high : float
        Excitation levels (N closed loop, V open loop).
    band : tuple of float
        ``(low, high)`` excitation band [rad/s].
    rules : dict
        Each derived value with its rule and the numbers it came from.
    """

    duration: float
    sample_time: float
    hold: float
    low: float
    high: float
    band: tuple[float, float]
    rules: dict


def gain_crossover(num: np.ndarray, den: np.ndarray, pid: PID) -> float | None:
    """Highest frequency where the sampled loop ``C(z) G_zoh(z)`` has unit gain [rad/s].

    Parameters
    ----------
    num, den : numpy.ndarray
        Continuous plant, controller output [V] -> sensor [V].
    pid : hydrocli.control.pid.PID
        The controller.

    Returns
    -------
    float or None
        ``None`` if the loop gain never crosses 1 below the controller's Nyquist frequency.
    """

    L = loop_tf(control.tf(num, den), pid)
    w = np.logspace(-3, np.log10(np.pi / pid.sample_time) - 1e-6, 4000)
    mag = np.abs(np.asarray(L(np.exp(1j * w * pid.sample_time))).ravel())
    above = np.flatnonzero(mag >= 1.0)
    if above.size == 0 or above[-1] == w.size - 1:
        return None
    k = above[-1]  # log-linear interpolation of |L| = 1 between k and k + 1
    a, b = np.log(mag[k]), np.log(mag[k + 1])
    f = a / (a - b) if a != b else 0.0
    return float(np.exp(np.log(w[k]) + f * (np.log(w[k + 1]) - np.log(w[k]))))


def plant_facts(ss: Any, pid: PID) -> PlantFacts:
    """Slowest time constant, crossover, static gain and poles of a linearisation.

    Parameters
    ----------
    ss : control.StateSpace
        The bench's linearisation (valve command [V] -> sensor [V]).
    pid : hydrocli.control.pid.PID
        The manifest's controller.
    """

    poles = np.linalg.eigvals(np.asarray(ss.A, float))
    tf = control.ss2tf(ss)
    num, den = np.ravel(tf.num[0][0]), np.ravel(tf.den[0][0])
    return PlantFacts(
        slowest_time_constant=float(1.0 / np.min(np.abs(poles.real))),
        crossover=gain_crossover(num, den, pid),
        dc_gain=float(np.real(control.dcgain(ss))),
        poles=poles,
    )


def small_signal_command(
    flow_gain: float, leakage: float, pressure_drop: float, command_to_opening: float
) -> float:
    """Largest valve command [V] for which the null linearisation's ``K_ce`` still holds.

    A metering edge open by ``x_v`` adds ``K_q |x_v| / (2 dp)`` to the pressure-flow
    coefficient; this is the command at which that reaches :data:`SMALL_SIGNAL_FRACTION` of
    the leakage coefficient ``C_l + C_tp`` the linearisation has at the null.

    Parameters
    ----------
    flow_gain : float
        ``K_q``, flow per unit opening at the operating point [m^3/s].
    leakage : float
        Null leakage plus cross leakage, ``C_l + C_tp`` [m^3/s/Pa].
    pressure_drop : float
        ``p_s - |p_L|`` at the operating point [Pa].
    command_to_opening : float
        Opening per volt of valve command, ``K_a / i_n`` [1/V].
    """
    opening = SMALL_SIGNAL_FRACTION * leakage * 2.0 * pressure_drop / flow_gain
    return opening / command_to_opening


def hold_band_edge(hold: float) -> float:
    """-3 dB edge of a random step sequence of hold ``hold`` [rad/s].

    Parameters
    ----------
    hold : float
        Hold time [s].
    """
    return HOLD_RULE / hold


def _multiple(limit: float, unit: float) -> float:
    """The largest whole multiple (>= 1) of ``unit`` not above ``limit``."""
    return unit * max(1, math.floor(limit / unit + 1e-9))


def design(
    facts: PlantFacts,
    controller_time: float,
    sensor_range: float,
    sensor_gain: float,
    loop: str,
    kp: float,
    output_limit: float,
) -> Design:
    """The identification experiment the rules of this module give for a plant.

    Parameters
    ----------
    facts : PlantFacts
        The bench's linearisation at the operating point.
    controller_time : float
        Controller sample time [s] (``dt`` and the hold are whole multiples of it).
    sensor_range : float
        Force-sensor range [N].
    sensor_gain : float
        Sensor gain [V/N].
    loop : str
        ``"closed_loop"`` (levels in N) or ``"open_loop"`` (levels in V).
    kp : float
        The controller's proportional gain (per sample, V/V).
    output_limit : float
        The controller's output limit [V].
    """
    tau = facts.slowest_time_constant
    wc = facts.crossover if facts.crossover is not None else math.pi / controller_time / 10
    wr = facts.resonance
    duration = float(math.ceil(RECORD_FACTOR * tau))
    bounds = {
        f"Nyquist pi/dt >= {NYQUIST_FACTOR:g} x loop crossover ({wc:.4g} rad/s)": math.pi
        / (NYQUIST_FACTOR * wc),
        f"at least {MIN_RECORD_SAMPLES} samples in the {duration:g} s record": duration
        / MIN_RECORD_SAMPLES,
    }
    if wr is not None:
        bounds[f"Nyquist pi/dt >= {RESONANCE_FACTOR:g} x the hydraulic resonance ({wr:.4g} "
               "rad/s)"] = math.pi / (RESONANCE_FACTOR * wr)  # fmt: skip
    binding = min(bounds, key=lambda k: bounds[k])
    dt = _multiple(bounds[binding], controller_time)
    if duration / dt < MIN_RECORD_SAMPLES:  # the controller's sample time binds: lengthen
        duration = float(math.ceil(MIN_RECORD_SAMPLES * dt))
    hold = _multiple(HOLD_RULE / (BAND_FACTOR * wc), dt)
    band = (1.0 / tau, min(hold_band_edge(hold), math.pi / dt))
    rules: dict = {
        "duration": {
            "value": duration,
            "rule": f"record >= {RECORD_FACTOR:g} x slowest time constant "
            f"({tau:.4g} s), rounded up to a whole second, and >= {MIN_RECORD_SAMPLES} samples",
        },
        "sample_time": {
            "value": dt,
            "rule": f"{binding} (the binding one of: {'; '.join(bounds)}), a whole multiple "
            f"of the controller's {controller_time:g} s",
        },
        "hold": {
            "value": hold,
            "rule": f"random-step -3 dB edge {HOLD_RULE:g}/hold >= {BAND_FACTOR:g} x crossover, "
            "a whole multiple of the sample time",
        },
        "crossover": wc,
        "crossover_source": "manifest controller on the linearisation"
        if facts.crossover is not None
        else "none found: a tenth of the controller's Nyquist frequency",
        "slowest_time_constant": tau,
        "resonance": wr,
        "dc_gain": facts.dc_gain,
    }
    if loop == "open_loop":
        low, high = _open_levels(facts, hold, sensor_range * sensor_gain, output_limit, rules)
    else:
        low, high = _closed_levels(sensor_range, sensor_gain, kp, output_limit, rules)
    return Design(duration, dt, hold, low, high, band, rules)


def _open_levels(facts, hold, range_v, output_limit, rules) -> tuple[float, float]:
    # random steps of hold h through a pole at 1/tau: the force's std is about
    # a * |K| * sqrt(h / (2 tau)) for uniform levels in [-a, a] (a/sqrt 3 rms, h << tau)
    spread = abs(facts.dc_gain) * math.sqrt(hold / (2.0 * facts.slowest_time_constant) / 3.0)
    a = min(FORCE_FRACTION * range_v / max(spread, 1e-12), output_limit)
    small = facts.small_signal
    limited = small is not None and small < a
    if limited:
        a = float(small)  # type: ignore[arg-type]
    rules["levels"] = {
        "value": [-a, a],
        "unit": "V",
        "rule": f"valve command +-a around the null: force std ~ {FORCE_FRACTION:g} x sensor "
        f"range ({range_v:g} V) at the plant's static gain {facts.dc_gain:.4g} through the "
        "slowest pole, within the controller's output limit"
        + (
            f", at most the small-signal command {small:.4g} V (the valve's pressure-flow "
            f"coefficient at the largest opening <= {SMALL_SIGNAL_FRACTION:g} x the null "
            "leakage: a larger opening lowers the static gain the record shows)"
            if small is not None
            else ""
        ),
        "small_signal": small,
        "limited_by": "small_signal" if limited else "force_spread_or_output_limit",
    }
    return -a, a


def _closed_levels(sensor_range, sensor_gain, kp, output_limit, rules) -> tuple[float, float]:
    kick = output_limit / (abs(kp) * sensor_gain) if kp else math.inf
    span = min(FORCE_FRACTION * sensor_range, kick)
    mid = 0.5 * sensor_range
    low, high = mid - span / 2, mid + span / 2
    rules["levels"] = {
        "value": [low, high],
        "unit": "N",
        "rule": f"force band of {FORCE_FRACTION:g} x sensor range ({sensor_range:g} N) around "
        f"its middle, span <= output limit / (kp K_fF) = {kick:.4g} N (the first-sample kick)",
    }
    return low, high
